# openapi.yaml - the dapple HTTP/JSON API, version 1 (../../shared/API.md is the
# contract; this document follows it and the server in server/ implements it).
# Kept in sync with api/api_route.c (routes), api/api_render.c (render fields)
# and api/api_json.c (response shapes).
openapi: 3.0.3
info:
  title: dapple
  version: "1"
  description: |
    Soft shadows and ambient occlusion through aggregate geometry, rendered by a
    resident-scene server. Scenes are loaded and prefiltered once, addressed by a
    content-hash id or a unique name, and rendered by worker threads.
    State-changing requests (POST, PUT, DELETE) and every route of an async job
    (GET /v1/render with async=true, GET /v1/jobs/{job}, GET /v1/jobs/{job}/image)
    need `Authorization: Bearer TOKEN` when the server was started with --token or
    --token-file (required for non-loopback addresses).
    Every error is a non-2xx status with the Error body.

    Extensions to API.md (README "Security"), on every route:
    - The Host header must name the server (its listening address, localhost on a
      loopback address, or an --allowed-host name): else 421 misdirected_request,
      field Host.
    - A POST, PUT or DELETE (or an async render) with an Origin other than the
      server's own is a 403 forbidden, field Origin, unless --allowed-origin names it.
    - A JSON body needs Content-Type application/json (or application/...+json), a
      scene file application/octet-stream; anything else, or none: 415, field
      Content-Type. A body on a route that takes none is a 413, field body.
    - Limits beyond API.md's: --max-request-rays (1e9 camera plus occlusion rays per
      render, 413 field rays), --max-render-seconds (300; the render is stopped: 413,
      or job state failed), --max-result-bytes (256M of finished async images kept,
      oldest dropped first), --max-transfers (4 scene files sent or received at once,
      503 beyond). An over-long body is answered 413 as soon as its
      Content-Length is read, and the connection closed gracefully.
servers:
  - url: http://127.0.0.1:8080
security: [{}, {bearer: []}]
paths:
  /healthz:
    get:
      summary: Liveness
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema:
                type: object
                required: [status, version, uptime_s]
                properties:
                  status: {type: string, enum: [ok]}
                  version: {type: string}
                  uptime_s: {type: number}
                  workers: {type: integer}
                  isa: {type: string, enum: [scalar, sse2, avx2, avx512], description: the SIMD path the traversals run on}
                  workers_busy: {type: integer}
                  jobs_queued: {type: integer}
                  jobs_running: {type: integer}
  /readyz:
    get:
      summary: Readiness - 200 once every scene given at start-up is ready
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema: {type: object, properties: {ready: {type: boolean}}}
        "503": {$ref: "#/components/responses/Busy"}
  /metrics:
    get:
      summary: Prometheus text exposition
      description: |
        dapple_requests_total{route,code}, dapple_render_seconds (histogram),
        dapple_rays_total{kind=camera|shadow|ao}, dapple_scenes_resident,
        dapple_scenes{state}, dapple_scene_bytes, dapple_scene_bytes_budget,
        dapple_prefilter_seconds_total, dapple_prepare_seconds_total, dapple_jobs{state},
        dapple_queue_capacity, dapple_workers{state}, dapple_http_requests_in_flight,
        dapple_uptime_seconds.
      responses:
        "200":
          description: Metrics.
          content:
            text/plain: {schema: {type: string}}
  /:
    get:
      summary: The web page (clients/web/, compiled into dappled) - scene list, parameters, orbit camera, async renders with progress and cancel, ordinary and prefiltered side by side
      responses:
        "200":
          description: HTML.
          content:
            text/html: {schema: {type: string}}
  /v1/scenes:
    get:
      summary: Every resident scene
      responses:
        "200":
          description: Summaries.
          content:
            application/json:
              schema:
                type: object
                properties:
                  scenes: {type: array, items: {$ref: "#/components/schemas/SceneSummary"}}
    post:
      summary: Load and prefilter a scene
      description: |
        The id is a content hash (SHA-256, hex) of the canonical scene description
        (keys sorted), the bytes of every mesh file it names and the id version: the
        same scene posted twice gets the same id and is loaded and prefiltered once.
        Mesh paths are relative to --scene-root; absolute paths, ".." and symlinks
        leaving the root are a 400. The answer comes once the description is parsed
        and its geometry loaded (so every input error is reported here).
      parameters:
        - name: wait
          in: query
          description: "1 or true: answer only when the scene is ready (201, or 200 if it was resident) or failed (its error)."
          schema: {type: string}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/SceneDescription"}
      responses:
        "202":
          description: Accepted; loading and prefiltering in the background.
          headers:
            Location: {schema: {type: string}, description: "/v1/scenes/{id}"}
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string}
                  name: {type: string}
                  state: {type: string, enum: [loading]}
                  status_url: {type: string}
        "200":
          description: Already resident (or ready, with wait=1).
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SceneSummary"}
        "201":
          description: "With wait=1: loaded, prefiltered and ready."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SceneSummary"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/Unprocessable"}
        "503": {$ref: "#/components/responses/Busy"}
  /v1/scenes/{id}:
    parameters:
      - {name: id, in: path, required: true, description: Scene id or unique name, schema: {type: string}}
    get:
      summary: One scene's summary
      responses:
        "200":
          description: Summary.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SceneSummary"}
        "404": {$ref: "#/components/responses/NotFound"}
    delete:
      summary: Unlist a scene; renders already running on it finish first, then it is freed
      responses:
        "204": {description: Deleted.}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/renders:
    post:
      summary: Render an image (or, with async, start a job)
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/RenderRequest"}
      responses:
        "200": {$ref: "#/components/responses/Image"}
        "202": {$ref: "#/components/responses/JobAccepted"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "422": {$ref: "#/components/responses/Unprocessable"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "503": {$ref: "#/components/responses/Busy"}
  /v1/render:
    get:
      summary: The same as POST /v1/renders with the fields as flat query parameters
      description: |
        Every RenderRequest field; nested ones flattened: camera.eye=0,3,10,
        camera.look_at=..., camera.up=..., camera.fov_deg=40, tile=X,Y,W,H or
        tile.x=...&tile.y=...&tile.width=...&tile.height=..., force=true, async=true.
        Unknown parameters are a 400.
      parameters:
        - {name: scene, in: query, schema: {type: string}}
        - {name: effect, in: query, schema: {type: string, enum: [shadow, ao]}}
        - {name: mode, in: query, schema: {type: string, enum: [prefiltered, ordinary, auto]}}
        - {name: width, in: query, schema: {type: integer}}
        - {name: height, in: query, schema: {type: integer}}
        - {name: spp, in: query, schema: {type: integer}}
        - {name: rays, in: query, schema: {type: integer}}
        - {name: light, in: query, schema: {type: integer}}
        - {name: camera.eye, in: query, schema: {type: string}, example: "0,3,10"}
        - {name: camera.look_at, in: query, schema: {type: string}}
        - {name: camera.up, in: query, schema: {type: string}}
        - {name: camera.fov_deg, in: query, schema: {type: number}}
        - {name: ao_distance, in: query, schema: {type: number}}
        - {name: tile, in: query, schema: {type: string}, example: "0,0,128,128"}
        - {name: seed, in: query, schema: {type: integer}}
        - {name: output, in: query, schema: {type: string, enum: [visibility, shaded]}}
        - {name: format, in: query, schema: {type: string, enum: [png, exr, tiff, pfm, json]}}
        - {name: force, in: query, schema: {type: boolean}}
        - {name: async, in: query, schema: {type: boolean}, description: with --token, needs the token; from a cross-origin page, a 403}
        - {name: estimate_error, in: query, schema: {type: boolean}}
        - {name: target_rmse, in: query, schema: {type: number}}
        - {name: time_budget_ms, in: query, schema: {type: number}}
      responses:
        "200": {$ref: "#/components/responses/Image"}
        "202": {$ref: "#/components/responses/JobAccepted"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "422": {$ref: "#/components/responses/Unprocessable"}
        "503": {$ref: "#/components/responses/Busy"}
  /v1/jobs/{job}:
    parameters:
      - name: job
        in: path
        required: true
        schema: {type: string}
        description: >
          32 hex digits, after "NAME-" when the server runs with --job-prefix NAME (extension: a
          load balancer routes /v1/jobs/NAME-... back to the node running the job, clients/haproxy)
    get:
      summary: An async job's state and progress
      responses:
        "200":
          description: Status.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobStatus"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
    delete:
      summary: Cancel a queued or running job (workers stop within 100 ms); a finished job is unchanged
      responses:
        "200":
          description: Status after cancelling.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobStatus"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/scenes/{id}/prefiltered:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}, description: scene id (or name for GET)}
    get:
      summary: The ready scene as a prefiltered scene file (what farm nodes share)
      description: >
        Self-describing, versioned (format 2), checksummed: a 128-byte header (magic DAPPLSC, format
        version, endianness marker, sizes, a two-level SHA-256 of the rest, scene id), a table of
        tagged sections and 64-byte aligned flat arrays that a reader maps and uses in place (the BVH2,
        the wide tree and its triangle blocks, node opacities, flags, heights, diagonals) plus the
        scene's lights, camera, effects and prefilter settings as JSON (README, "Farm"). Encoded off
        the HTTP threads. Daemons started with --peer fetch scenes through this route.
      responses:
        "200":
          description: the scene file
          headers:
            X-Dapple-Content-Id: {schema: {type: string}, description: the id a peer installs this file under (PUT)}
          content: {application/octet-stream: {schema: {type: string, format: binary}}}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "503": {$ref: "#/components/responses/Busy"}
    put:
      summary: Install a scene file received from a peer
      description: >
        Verified before use (magic, version, byte order, sizes, checksum, every index and value the
        traversal relies on), and the id in the URL must be the file's content id, re-derived from the
        file (SHA-256 over "dapple-scenefile-content/2\n" and the checksum recomputed from everything
        after its 128-byte header;
        the GET names it in X-Dapple-Content-Id); the id written in the file is not trusted. The scene
        is listed under that content id. A bad file is a 400 naming the field (file or id) and changes
        nothing. Limited by --max-file-bytes (256 MiB) and --max-transfers.
      security: [{bearer: []}]
      requestBody:
        required: true
        content: {application/octet-stream: {schema: {type: string, format: binary}}}
      responses:
        "201": {description: installed and ready, content: {application/json: {schema: {$ref: "#/components/schemas/SceneSummary"}}}}
        "200": {description: that id is resident already, content: {application/json: {schema: {$ref: "#/components/schemas/SceneSummary"}}}}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "503": {$ref: "#/components/responses/Busy"}
  /v1/scenes/{id}/accuracy:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}, description: scene id or name}
    get:
      summary: The measured error-vs-time curve of both modes for a frame (extension, issue 15)
      description: >
        Takes GET /v1/render's query fields for the frame (effect, width, height, spp, camera.*, tile,
        light, ao_distance, seed, output) except scene, rays, target_rmse, time_budget_ms, async and
        format (400 naming them). Runs the planner's pilot as a job on the render workers (it takes a
        place in the queue: 503 busy when full; stopped by --max-render-seconds: 413; cancelled when the
        client goes away) and answers its points and the model's fit per mode, for clients to plot.
      responses:
        "200":
          description: the curve
          content: {application/json: {schema: {$ref: "#/components/schemas/Accuracy"}}}
        "400": {$ref: "#/components/responses/BadRequest"}
        "404": {$ref: "#/components/responses/NotFound"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "503": {$ref: "#/components/responses/Busy"}
  /v1/jobs/{job}/image:
    parameters:
      - {name: job, in: path, required: true, schema: {type: string}}
    get:
      summary: The image of a finished job (kept for --job-ttl seconds, --max-jobs jobs and --max-result-bytes bytes)
      responses:
        "200": {$ref: "#/components/responses/Image"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
components:
  securitySchemes:
    bearer: {type: http, scheme: bearer}
  schemas:
    Vec3: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: object
          required: [code, message, field]
          properties:
            code:
              type: string
              enum: [bad_request, unauthorized, forbidden, not_found, method_not_allowed, conflict,
                     misdirected_request, too_large, unsupported_media_type, unprocessable, internal, busy]
            message: {type: string}
            field: {type: string, nullable: true, example: camera.fov_deg}
    Camera:
      type: object
      additionalProperties: false
      properties:
        eye: {$ref: "#/components/schemas/Vec3"}
        look_at: {$ref: "#/components/schemas/Vec3"}
        up: {$ref: "#/components/schemas/Vec3"}
        fov_deg: {type: number, exclusiveMinimum: true, minimum: 0, exclusiveMaximum: true, maximum: 180}
    SceneDescription:
      type: object
      description: The scene description of API.md (unknown fields are a 400).
      required: [geometry]
      properties:
        name: {type: string, pattern: "^[A-Za-z0-9._-]*$", maxLength: 63}
        geometry:
          type: array
          minItems: 1
          items:
            type: object
            description: Exactly one of mesh, procedural, triangles; opacity in [0, 1]; transform {translate, rotate_deg, scale}.
            properties:
              alpha_texture:
                description: >-
                  Extension (README, Alpha-textured cards): an image (PNG, JPEG, TIFF, EXR, TGA) whose channel
                  cuts the item's triangles out; a crossing composites T *= 1 - opacity * a(u, v), a camera ray
                  hits where a(u, v) >= alpha_cutoff. A path obeys the mesh path rules (beneath --scene-root).
                  Without it, a mesh's materials give it (OBJ map_d, the alpha of map_Kd, glTF baseColorTexture
                  alpha with alphaMode MASK or BLEND); false ignores them. Missing: 422, unreadable or refused:
                  400, over 16384 a side or 2^26 texels: 413, each naming geometry[i].alpha_texture.
                oneOf: [{type: string}, {type: boolean, enum: [false]}]
              alpha_channel: {type: integer, minimum: 0, maximum: 63, description: "Extension: the channel read (default: the alpha channel, else the last)"}
              alpha_mode: {type: string, enum: [blend, mask], description: "Extension: blend composites a(u, v); mask composites 0 or the whole opacity (a >= alpha_cutoff). Default: the material's, else blend"}
              alpha_cutoff: {type: number, minimum: 0, maximum: 1, default: 0.5}
              alpha_wrap: {type: string, enum: [repeat, clamp], description: "Extension: UVs outside [0, 1]; default: the material's, else repeat"}
              uv:
                type: array
                items: {type: number}
                description: "Extension, triangles items only: 6 numbers per triangle (u v of each vertex), needed with alpha_texture"
        lights: {type: array, maxItems: 64, items: {type: object}}
        camera: {$ref: "#/components/schemas/Camera"}
        effects: {type: array, items: {type: string, enum: [shadow, ao]}}
        ao: {type: object, properties: {distance: {type: number}}}
        prefilter:
          type: object
          properties:
            basis: {type: string, enum: [cube3, sh6, dc]}
            classify: {type: string, enum: [auto, translucent, opaque]}
            method: {type: string, enum: [estimate, measure, auto], description: "auto (extension): the estimate where the pieces' arrangement cannot move it by more than 0.05, rays elsewhere (README, Prefiltered occlusion)."}
            hc: {type: integer, minimum: 0, maximum: 16}
            samples: {type: integer, minimum: 1, maximum: 16}
            lambda:
              description: "A number, or (extension) \"auto\", the default: each effect's lambda chosen among 1, 0.7 and 0.5 by a calibration render of the scene at its first render, or 0 (no stops: ordinary rays, the ordinary image) where stopping does not pay (README, Choosing lambda per scene); a render's stats name the one chosen (plan.lambda). 1 is the paper's rule."
              oneOf:
                - {type: number, minimum: 0, maximum: 64}
                - {type: string, enum: [auto]}
            band: {type: number, minimum: 0, maximum: 0.99}
            min_height: {type: integer, minimum: 0, maximum: 255}
            near: {type: number, minimum: 0, maximum: 16, description: "extension: a ray stops only at nodes at least this many box diagonals from its origin (t0 >= near * diagonal); unset: 2 for shadow rays, 0 for AO rays (README, Stops near the origin)."}
            transmittance: {type: string, enum: [gradient, chord, flat], default: gradient, description: "Extension: how a stop composites a node (README, Prefiltered occlusion)."}
            stop_levels: {type: string, enum: [all, wide], default: all, description: "Extension: a ray may stop at any BVH2 level (all) or only at the wide tree's children (wide; README, Which levels a ray stops at)."}
    SceneSummary:
      type: object
      properties:
        id: {type: string, description: SHA-256 hex content hash}
        name: {type: string}
        state: {type: string, enum: [loading, prefiltering, ready, failed]}
        error: {nullable: true, allOf: [{$ref: "#/components/schemas/Error/properties/error"}]}
        triangles: {type: integer}
        degenerate_dropped: {type: integer}
        bvh_nodes: {type: integer, nullable: true}
        bytes: {type: integer}
        bounds:
          nullable: true
          type: object
          properties:
            min: {$ref: "#/components/schemas/Vec3"}
            max: {$ref: "#/components/schemas/Vec3"}
        effects: {type: array, nullable: true, items: {type: string}}
        lights: {type: array, nullable: true, items: {type: object}}
        camera: {nullable: true, allOf: [{$ref: "#/components/schemas/Camera"}]}
        ao_distance: {type: number}
        prefilter:
          nullable: true
          type: object
          properties:
            basis: {type: string}
            classify: {type: string}
            seconds: {type: number}
            translucent_nodes: {type: integer}
            opaque_nodes: {type: integer}
            method: {type: string, enum: [estimate, measure, auto]}
            measured_nodes: {type: integer, description: "nodes measured by rays in this daemon's prefilter (0 for a scene read from a file)"}
            transmittance: {type: string, enum: [gradient, chord, flat]}
            stop_levels: {type: string, enum: [all, wide]}
            lambda:
              description: "Extension: the scene's prefilter.lambda, a number or \"auto\"."
              oneOf:
                - {type: number}
                - {type: string, enum: [auto]}
            lambda_chosen:
              type: object
              description: "Extension, with lambda \"auto\": per declared effect whose prefiltered renders it calibrated (while preparing the scene), the lambda a render at the scene's default spp and rays takes (0: no stops, ordinary rays); a render at other rays may take another (its stats name it)."
              additionalProperties: {type: number}
        all_opaque: {type: boolean}
        textured_triangles: {type: integer, description: "Extension: triangles that read an alpha texture"}
        alpha_textures:
          type: array
          description: "Extension: the scene's resident coverage maps"
          items:
            type: object
            properties:
              source: {type: string}
              width: {type: integer}
              height: {type: integer}
              mode: {type: string, enum: [blend, mask]}
              cutoff: {type: number}
              wrap: {type: string, enum: [repeat, clamp]}
              mean_coverage: {type: number}
        load_seconds: {type: number}
        build_seconds: {type: number, nullable: true}
        prepare_seconds: {type: number}
        renders: {type: integer, description: renders holding the scene now}
        source:
          type: string
          nullable: true
          enum: [built, cache, peer, upload, file]
          description: >
            Where the ready scene came from (extension): built here, mapped from --cache-dir, fetched
            from a --peer, installed by PUT .../prefiltered, or a --scene FILE.dapple; null until ready.
        source_seconds: {type: number, nullable: true, description: how long getting it from there took (built - load plus prepare)}
    RenderRequest:
      type: object
      additionalProperties: false
      properties:
        scene: {type: string, default: default, description: id or name}
        effect: {type: string, enum: [shadow, ao], description: "default: the scene's first effect"}
        force: {type: boolean, default: false, description: render an effect the scene does not declare}
        mode:
          type: string
          enum: [prefiltered, ordinary, auto]
          default: prefiltered
          description: >
            auto (extension, issue 15): a pilot on a sparse subset of the pixels decides between
            prefiltered at the rays asked and ordinary in the same predicted time (the lower predicted
            error wins; plan.planner and X-Dapple-Plan say which and why; without estimate_error,
            ordinary's count fills its stratified grid: n = m^2 or m(m-1)). With target_rmse or
            time_budget_ms, a mode given restricts the planner to it; auto or none lets it choose.
        width: {type: integer, minimum: 1, maximum: 16384, default: 256}
        height: {type: integer, minimum: 1, maximum: 16384, default: 256}
        spp: {type: integer, minimum: 1, maximum: 4096, default: 4}
        rays: {type: integer, minimum: 1, maximum: 4096, default: 16}
        light: {type: integer, minimum: 0, default: 0}
        camera: {$ref: "#/components/schemas/Camera"}
        ao_distance: {type: number}
        tile:
          type: object
          required: [x, y, width, height]
          properties:
            x: {type: integer}
            y: {type: integer}
            width: {type: integer}
            height: {type: integer}
        seed: {type: integer, minimum: 0, default: 1}
        output: {type: string, enum: [visibility, shaded], default: visibility}
        format: {type: string, enum: [png, exr, tiff, pfm, json], default: png}
        async: {type: boolean, default: false}
        estimate_error:
          type: boolean
          default: false
          description: >
            Extension (issue 15): render each camera sample's rays as two interleaved halves on
            independent stratified patterns; the statistics carry estimated_rmse, the noise of the
            image (sqrt(mean (A - B)^2 x n_a n_b / N^2): half the RMS difference of the halves for even
            N). Needs rays >= 2 unless the light has no extent. Implied by target_rmse and time_budget_ms.
            The image differs from the same render without it (other ray patterns), and is as
            deterministic.
        target_rmse:
          type: number
          minimum: 0.000001
          maximum: 1
          description: >
            Extension (issue 15), instead of rays: the planner's pilot (sized for the render it plans:
            a scout of both modes, then about 10% of the cheaper predicted render) measures per mode the
            noise, the prefiltered bias against an ordinary reference of the same pixels (16 to 128 rays,
            following the target) and the CPU cost per pixel, and picks the mode and rays per sample that reach this RMSE (against the ordinary
            expectation at the request's camera samples) at least predicted cost. Unreachable within the
            limits (rays 4096, total rays, --max-request-rays): 422 unprocessable, field target_rmse,
            naming the smallest reachable error and its predicted CPU time (async: the job fails with
            that error). With rays: 400 field rays. The pilot is the render job's first piece of work:
            cancelled with it, and within its --max-render-seconds (413 naming the flag).
        time_budget_ms:
          type: number
          minimum: 0.001
          maximum: 1000000000
          description: >
            Extension (issue 15), instead of rays: CPU milliseconds (summed over the threads that
            render; an idle server with W workers takes about T/W of wall time) for pilot and render
            together; the planner picks the least predicted error within it. The pilot aims at 6% of
            the budget (at most 10%, stated). Too small for the cheapest plan: 422 field time_budget_ms.
            A pilot that would trace over the ray limits even at one 2x2 tile: 413 field spp.
            With target_rmse: 400 field time_budget_ms.
    Planner:
      type: object
      description: What the planner chose (stats.plan.planner; extension, issue 15).
      properties:
        goal: {type: string, enum: [target_rmse, time_budget_ms, mode_auto]}
        mode: {type: string, enum: [prefiltered, ordinary]}
        rays: {type: integer}
        predicted_rmse: {type: number}
        predicted_cpu_seconds: {type: number, description: the render's, pilot not included}
        pilot_cpu_seconds: {type: number}
        pilot_pixels: {type: integer}
        runner_up:
          type: object
          description: the other mode's best plan for the same goal (for auto, the other mode in the same time)
          properties:
            mode: {type: string}
            rays: {type: integer}
            predicted_rmse: {type: number}
            predicted_cpu_seconds: {type: number}
        why: {type: string, description: the same text as X-Dapple-Plan's "planner:" part}
    Accuracy:
      type: object
      description: GET /v1/scenes/{id}/accuracy (extension, issue 15)
      properties:
        effect: {type: string}
        width: {type: integer}
        height: {type: integer}
        spp: {type: integer}
        pilot_pixels: {type: integer}
        pilot_cpu_seconds: {type: number}
        reference_rays: {type: integer}
        modes:
          type: object
          description: prefiltered (null when its rays would stop at no node) and ordinary
          additionalProperties:
            type: object
            properties:
              points:
                type: array
                description: the pilot's measurements; seconds are CPU seconds for the whole frame
                items:
                  type: object
                  properties:
                    rays: {type: integer}
                    rmse: {type: number}
                    noise: {type: number}
                    bias: {type: number}
                    seconds: {type: number}
              fit:
                type: array
                description: the model at 1, 2, 4, ... 4096 rays
                items:
                  type: object
                  properties:
                    rays: {type: integer}
                    rmse: {type: number}
                    seconds: {type: number}
    Stats:
      type: object
      description: Also the X-Dapple-Stats header (compact JSON).
      properties:
        render_seconds: {type: number}
        camera_rays: {type: integer}
        shadow_rays: {type: integer}
        ao_rays: {type: integer}
        occlusion_rays: {type: integer}
        node_visits: {type: integer}
        triangle_tests: {type: integer}
        isa: {type: string, enum: [scalar, sse2, avx2, avx512], description: the SIMD path the render ran on}
        terminated_at_nodes: {type: integer}
        rays_per_second: {type: number}
        tiles: {type: integer}
        worker_seconds: {type: number}
        cpu_seconds: {type: number, description: CPU time of the rendering threads (extension)}
        estimated_rmse: {type: number, description: "with estimate_error: the image's noise from its halves (extension)"}
        predicted_rmse: {type: number, description: "planned renders: the planner's prediction (extension)"}
        pilot_seconds: {type: number, description: "planned renders: the pilot's CPU seconds (extension)"}
        plan:
          type: object
          properties:
            effect: {type: string}
            mode: {type: string}
            light: {type: string}
            rays_per_sample: {type: integer}
            any_hit: {type: boolean}
            prefiltered: {type: boolean}
            lambda: {type: number, description: "Extension: the lambda the prefiltered rays stopped by (with prefilter.lambda \"auto\", the one chosen; 0 where auto chose to stop nowhere, prefiltered false); absent when no ray could stop."}
            band: {type: number, description: "Extension: the blending band they stopped by (with prefilter.lambda \"auto\" below lambda 1: half the scene's); absent when no ray could stop."}
            skipped: {type: string}
            planner: {$ref: "#/components/schemas/Planner"}
    JobStatus:
      type: object
      properties:
        job: {type: string}
        state: {type: string, enum: [queued, running, done, failed, cancelled]}
        progress: {type: number, minimum: 0, maximum: 1}
        scene: {type: string}
        status_url: {type: string}
        image_url: {type: string}
        queued_seconds: {type: number}
        stats: {nullable: true, allOf: [{$ref: "#/components/schemas/Stats"}]}
        error:
          nullable: true
          type: object
          description: >
            A failed or cancelled job's error, as an error response's {code, message, field}; field names
            the offending request field where there is one (extension: e.g. target_rmse for a planned
            job whose target is out of reach), else null.
  responses:
    Image:
      description: The image (or, for format json, the statistics).
      headers:
        X-Dapple-Stats: {schema: {type: string}, description: compact JSON, see Stats}
        X-Dapple-Plan: {schema: {type: string}, description: which passes ran, which were skipped and why}
        X-Dapple-Scene: {schema: {type: string}, description: the scene id rendered}
      content:
        image/png: {schema: {type: string, format: binary}}
        image/x-exr: {schema: {type: string, format: binary}}
        image/tiff: {schema: {type: string, format: binary}}
        image/x-portable-floatmap: {schema: {type: string, format: binary}}
        application/json:
          schema:
            type: object
            properties:
              stats: {$ref: "#/components/schemas/Stats"}
              settings: {type: object}
              plan: {type: string}
    JobAccepted:
      description: Accepted as an async job.
      headers:
        Location: {schema: {type: string}}
      content:
        application/json:
          schema:
            type: object
            properties:
              job: {type: string}
              status_url: {type: string}
              state: {type: string, enum: [queued]}
    BadRequest: {description: bad_request, content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    Unauthorized: {description: unauthorized (WWW-Authenticate Bearer), content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    NotFound: {description: not_found, content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    Conflict: {description: "conflict: name taken, scene not ready, job not done or cancelled", content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    TooLarge: {description: "too_large: body, total rays (2^34, --max-request-rays), render time (--max-render-seconds), pixel memory or scene budget", content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    UnsupportedMediaType: {description: "unsupported_media_type: a JSON body without Content-Type application/json, a scene file without application/octet-stream", content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    Forbidden: {description: "forbidden: a state-changing request from a cross-origin page (Origin not the server's own nor an --allowed-origin)", content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    Misdirected: {description: "misdirected_request: the Host header names another server (DNS rebinding); see --allowed-host", content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    Unprocessable: {description: "unprocessable: valid JSON, impossible scene", content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}}
    Busy:
      description: "busy: queue full (a sync render first waits up to the server's --queue-wait for a slot, an async one does not), shutting down, not ready, or a request other than /healthz, /readyz and /metrics on a connection past --max-connections-per-ip (answered with Connection: close)"
      headers:
        Retry-After: {schema: {type: integer}}
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
