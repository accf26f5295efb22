/* dapple.h - the public core API: what api/ and server/ may use of core, and
 * the one core header they include (tests/integration/layering.sh checks it).
 * A scene is an opaque handle with a reference count (dp_scene_retain,
 * dp_scene_release), read through the accessors of scene.h; beside it, renders,
 * images, prefiltered scene files, the default scene, errors that name their
 * field, JSON field readers, hashing, file reading and the clock. Every other
 * header under core/ is core's own, and its tests'. */
#ifndef DAPPLE_H
#define DAPPLE_H

#include "core/util/clock.h"          /* dp_now_seconds */
#include "core/util/dp_error.h"       /* dp_status, dp_error, dp_fail */
#include "core/util/fileio.h"         /* reading whole files */
#include "core/util/hash.h"           /* SHA-256, hex */
#include "core/util/jsonutil.h"       /* dp_json_*: fields read with errors that name them */
#include "core/util/parallel.h"       /* dp_parallel_for, dp_thread_background */
#include "core/util/path.h"           /* dp_path_resolve: the one path confinement */
#include "core/util/vec.h"            /* dp_vec3 */
#include "core/accel/isa.h"           /* dp_isa_*: the SIMD path of the traversals */
#include "core/scene/scene.h"         /* dp_scene: parse, load, prepare, retain/release, accessors */
#include "core/scene/default_scene.h" /* the built-in `default` scene */
#include "core/render/render.h"       /* dp_render_params, dp_render_validate, dp_render_plan, dp_render */
#include "core/render/planner.h"      /* dp_pilot_run, dp_plan_choose: target_rmse, time_budget_ms, mode auto */
#include "core/render/lambda_auto.h"  /* prefilter.lambda "auto": calibrations, dp_lambda_auto_prepare */
#include "core/io/image.h"            /* writing and encoding images */
#include "core/io/scenefile.h"        /* prefiltered scene files */

#endif
