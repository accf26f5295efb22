/* tracew_scalar.c - the wide traversals on the scalar path (tracew_body.h). */
#define TRACEW_SCALAR 1
#define TRACEW_FN(name) dp_tracew_##name##_scalar
#include "tracew_body.h"
