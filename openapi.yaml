openapi: 3.0.3
info:
  title: gearbox-diag
  version: 0.1.0
  description: |
    Tooth-root crack diagnosis for a single-stage spur gearbox from bearing-housing vibration.

    Every 4xx and 5xx response is an RFC 9457 problem details object
    (`application/problem+json`) carrying the request id, which is also sent in the
    `x-request-id` header of every response (a client may send its own). Request bodies must be
    `application/json`; unknown fields are rejected (422), malformed JSON (including `NaN` and
    `Infinity`, which JSON cannot spell) is a 400.

    The admin routes need `Authorization: Bearer <token>` with the token the server was started
    with (`GEARBOX_ADMIN_TOKEN`); without a configured token they answer 404.

    The service keeps several named models: `default` (the synthetic model) and others, one per
    plant, say, or the bundled `spectraquest`. `GET /model` and `POST /diagnose` take the name in
    `?model=NAME` and use `default` without it; a name no model is served under is a 404
    (`unknown-model`), a malformed one (not 1 to 64 letters, digits, `_` or `-`) a 400.
  license:
    name: MIT
servers:
  - url: http://127.0.0.1:8080
tags:
  - name: diagnosis
  - name: operations
  - name: admin
  - name: dashboard
paths:
  /:
    get:
      tags: [dashboard]
      operationId: dashboard
      summary: The browser dashboard for the plant's engineer (HTML, compiled into the binary)
      description: Diagnose a CSV or JSON record or a simulated one (verdict, probabilities per window, spectrum with mesh orders, synchronous average), the models and their metrics, and the admin API (token held in the page's memory). Strict Content-Security-Policy; no external resources.
      responses:
        '200':
          description: The page.
          content:
            text/html:
              schema: {type: string}
        '503': {$ref: '#/components/responses/Unavailable'}
  /dashboard.js:
    get:
      tags: [dashboard]
      operationId: dashboardScript
      summary: The dashboard's script
      responses:
        '200':
          description: JavaScript.
          content:
            text/javascript:
              schema: {type: string}
        '503': {$ref: '#/components/responses/Unavailable'}
  /dashboard.css:
    get:
      tags: [dashboard]
      operationId: dashboardStyles
      summary: The dashboard's styles
      responses:
        '200':
          description: CSS.
          content:
            text/css:
              schema: {type: string}
        '503': {$ref: '#/components/responses/Unavailable'}
  /diagnose:
    post:
      tags: [diagnosis]
      operationId: diagnose
      summary: Diagnose one record or a batch of records
      description: |
        A record holds simultaneous channels at one sample rate. It is checked against the active
        model's input contract (`GET /model`): the channels it names, their quantity and unit, the
        sample rate (or a higher one up to 16x whose ratio to it is an integer, decimated, or a
        fraction down/up with up <= 1000 and down <= 4096 such as 25.6 kHz for 20 kHz, resampled). Records longer than one
        window are split into windows, each diagnosed, and the windows combined.
        `shaft_speed_hz` is optional for a model with a sample rate: the speed is read from the
        record's mesh lines (the model's trained range widened by 20 %, or +-10 % around a given
        speed); a given speed more than 0.5 % off the record's loses to it, with a warning. A
        channel of quantity `tachometer` (once-per-revolution pulses or a square wave, any unit)
        gives the speed directly. The response's `shaft_speed` says which speed was used and
        where it came from; a record without a credible mesh line is a 422 `no-mesh-line`, and
        so is one whose speed was read from it (none given, or the given one too far off) when
        most of its windows' features then lie outside the model's training range, or whose
        mesh lines fill only every second (third, ...) harmonic of the best comb found, or
        stand halfway between its harmonics too: those are the lines of a shaft turning that
        many times faster, or half as fast, as the searched range allows (the detail names the
        likely speed). A record read at a speed (given, read from it or a tachometer's) more
        than 2 % outside the trained speeds is a 422 `outside-training`: the model would
        extrapolate in its operating point, so a verdict would be a guess. Within 2 % outside
        them, at a given or tachometer speed, a record most of whose windows lie outside the
        training range is a 422 `outside-training` too. At any given or
        tachometer speed, a record most of whose windows lie far outside it (more than a quarter
        of a feature's span beyond, for a model trained on 100 runs or more) is a 422
        `outside-training` too: another acquisition chain (a DAQ without an anti-alias filter),
        sensor or noise level than trained; the detail names the feature furthest out. A record
        holding mesh harmonics folded into its band from above the Nyquist frequency (a
        converter without an anti-alias filter), sent to a model trained through filters only,
        is a 422 `outside-training` as well; the detail names the strongest fold. A noisy
        record (its noisiest channel below 22.5 dB once averaged over its revolutions, the
        level below which answers carry the `the record is noisy:` warning) that reads as
        healthy or as the model's shallowest crack is a 422 `too-noisy`: at such noise the
        model tells neither from the other, so either verdict would be a guess; the detail
        gives the record length that would average it to a firm verdict. A noisy record that
        reads as a deeper crack is answered, with the warning.
      parameters:
        - $ref: '#/components/parameters/ModelName'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DiagnoseBody'
            example:
              sample_rate_hz: 20000
              shaft_speed_hz: 30
              channels:
                - name: pinion_y
                  quantity: acceleration
                  unit: m/s^2
                  samples: [0.1, 0.2, 0.15]
      responses:
        '200':
          description: The diagnosis (`results` in record order for a batch).
          content:
            application/json:
              schema:
                oneOf:
                  - $ref: '#/components/schemas/DiagnoseResponse'
                  - $ref: '#/components/schemas/DiagnoseBatchResponse'
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/UnknownModel'}
        '408': {$ref: '#/components/responses/BodyTimeout'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '429': {$ref: '#/components/responses/Overloaded'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /simulate:
    get:
      tags: [diagnosis]
      operationId: simulateGet
      summary: A synthetic record for given operating conditions (query parameters)
      description: |
        Returns exactly the request shape of `POST /diagnose`, so
        `curl .../simulate | curl --json @- .../diagnose` demonstrates the service. By default
        the channels, quantity, sample rate and length (one window) are what the active model
        needs.
      parameters:
        - {name: speed_hz, in: query, schema: {type: number, default: 30}, description: 'Input shaft speed, Hz (1 to 200).'}
        - {name: load_nm, in: query, schema: {type: number, default: 48.8}, description: 'Load torque, N m (0 to 2000).'}
        - {name: crack_depth_mm, in: query, schema: {type: number, default: 0}, description: 'Root crack depth on one pinion tooth, mm (0 healthy).'}
        - {name: crack_phase_rad, in: query, schema: {type: number, default: 0, minimum: -1000, maximum: 1000}, description: 'Pinion angle of the cracked tooth at t = 0, rad (-1000 to 1000).'}
        - {name: snr_db, in: query, schema: {type: number}, description: 'White noise at this SNR, dB (-40 to 200); none if absent.'}
        - {name: seed, in: query, schema: {type: integer, minimum: 0, default: 0}}
        - {name: duration_s, in: query, schema: {type: number}, description: 'Record length, s (default one model window; at most the server limit, 10 s by default).'}
        - {name: transient_s, in: query, schema: {type: number, default: 0.2}, description: 'Start-up transient simulated and discarded, s (0 to 2).'}
        - {name: sample_rate_hz, in: query, schema: {type: number}, description: 'Output sample rate, Hz (default the model''s).'}
        - {name: channels, in: query, schema: {type: string, example: 'pinion_y,gear_y'}, description: 'Comma-separated sensor locations: pinion_y, gear_y.'}
        - {name: quantity, in: query, schema: {$ref: '#/components/schemas/Quantity'}}
        - $ref: '#/components/parameters/ModelName'
      responses:
        '200':
          description: A record in the /diagnose request shape.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DiagnoseRequest'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/UnknownModel'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '429': {$ref: '#/components/responses/Overloaded'}
        '503': {$ref: '#/components/responses/Unavailable'}
    post:
      tags: [diagnosis]
      operationId: simulatePost
      summary: A synthetic record for given operating conditions (JSON body, optional)
      parameters:
        - $ref: '#/components/parameters/ModelName'
      requestBody:
        required: false
        content:
          application/json:
            schema: {$ref: '#/components/schemas/SimulateRequest'}
            example: {crack_depth_mm: 2.2, snr_db: 20, seed: 7, duration_s: 0.2}
      responses:
        '200':
          description: A record in the /diagnose request shape.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DiagnoseRequest'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/UnknownModel'}
        '408': {$ref: '#/components/responses/BodyTimeout'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '429': {$ref: '#/components/responses/Overloaded'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /health:
    get:
      tags: [operations]
      operationId: health
      summary: Liveness (the process answers)
      responses:
        '200':
          description: Alive.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Health'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /ready:
    get:
      tags: [operations]
      operationId: ready
      summary: Readiness (a model is loaded and the server is not draining)
      responses:
        '200':
          description: Ready for traffic.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Ready'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /model:
    get:
      tags: [operations]
      operationId: model
      summary: A served model's metadata, input contract and training metrics
      parameters:
        - $ref: '#/components/parameters/ModelName'
      responses:
        '200':
          description: The model served under the name (`default` without one).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ModelInfo'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/UnknownModel'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus metrics (text exposition format 0.0.4)
      responses:
        '200':
          description: Request counts and latency histograms by route and status, diagnoses by verdict, retrain jobs, the active model.
          content:
            text/plain:
              schema: {type: string}
        '503': {$ref: '#/components/responses/Unavailable'}
  /admin/retrain:
    post:
      tags: [admin]
      operationId: retrain
      summary: Start a retrain job (one at a time)
      description: |
        The body is a training configuration (every field optional; an empty body trains the
        default recipe of `models/default.toml`) with two more optional fields: `model`, the
        name the new version is for (`default` if absent; a new name is created), and `dataset`,
        the id of an uploaded dataset (`POST /admin/datasets`) to train on instead of simulated
        runs. `recordings` (a server path) cannot be set by a client (422). The job trains on its
        own thread; when it finishes it saves the model as a new version of its name and
        activates it only if its held-out accuracy reaches the quality gate. A failed or
        cancelled job never touches any served model, and other names are never touched.
      security: [{bearerAuth: []}]
      requestBody:
        required: false
        content:
          application/json:
            schema: {$ref: '#/components/schemas/RetrainRequest'}
            example: {model: plant-7, dataset: 3f0c2a4e-8d7b-4c1e-9a51-2b6f0d9e7c13, seed: 7}
      responses:
        '202':
          description: The job started.
          headers:
            Location:
              description: The job's URL.
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/JobStatus'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/Conflict'}
        '408': {$ref: '#/components/responses/BodyTimeout'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '507': {$ref: '#/components/responses/InsufficientStorage'}
  /admin/jobs:
    get:
      tags: [admin]
      operationId: listJobs
      summary: Recent retrain jobs, newest first
      security: [{bearerAuth: []}]
      responses:
        '200':
          description: The jobs.
          content:
            application/json:
              schema:
                type: object
                required: [jobs]
                properties:
                  jobs:
                    type: array
                    items: {$ref: '#/components/schemas/JobStatus'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /admin/jobs/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      tags: [admin]
      operationId: getJob
      summary: A job's state, stage, progress, metrics or error
      security: [{bearerAuth: []}]
      responses:
        '200':
          description: The job.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/JobStatus'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
    delete:
      tags: [admin]
      operationId: cancelJob
      summary: Ask a running job to stop (on this replica, or on the one running it, through the store)
      security: [{bearerAuth: []}]
      responses:
        '202':
          description: Cancellation requested; the job ends as `cancelled` shortly (a job of another replica at that replica's next lease renewal).
          content:
            application/json:
              schema: {$ref: '#/components/schemas/JobStatus'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/Conflict'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '507': {$ref: '#/components/responses/InsufficientStorage'}
  /admin/models:
    get:
      tags: [admin]
      operationId: listModels
      summary: Every model name with its versions and the one it serves
      description: |
        `models` lists every name (`default` first): the model it serves (`active`, absent if
        none), what serves it without an `active` pointer (`fallback`: the embedded default, or a
        bundled file), and its versions on disk. The top-level `active`, `embedded` and
        `versions` are those of `default`, as in the first version of this API.
      security: [{bearerAuth: []}]
      responses:
        '200':
          description: The registry.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ModelList'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /admin/models/{version}/activate:
    parameters:
      - {name: version, in: path, required: true, schema: {type: string}}
    post:
      tags: [admin]
      operationId: activateModel
      summary: Make a saved version (or the name's fallback version) the one a name serves
      description: |
        Rollback or roll forward of the name in `?model=` (`default` without), without the
        quality gate. The version of the name's fallback (the embedded default for `default`,
        the bundled file for a bundled name) is accepted too. The name's `active` pointer file is
        written atomically before the in-memory swap; requests already running finish on the old
        model.
      security: [{bearerAuth: []}]
      parameters:
        - $ref: '#/components/parameters/ModelName'
      responses:
        '200':
          description: The model the name now serves.
          content:
            application/json:
              schema:
                type: object
                required: [model, active]
                properties:
                  model: {type: string}
                  active: {$ref: '#/components/schemas/ActiveModelRef'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '507': {$ref: '#/components/responses/InsufficientStorage'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/Conflict'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /admin/datasets:
    get:
      tags: [admin]
      operationId: listDatasets
      summary: Uploaded datasets of labelled recordings, newest first
      security: [{bearerAuth: []}]
      responses:
        '200':
          description: The datasets.
          content:
            application/json:
              schema:
                type: object
                required: [datasets]
                properties:
                  datasets:
                    type: array
                    items: {$ref: '#/components/schemas/DatasetSummary'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
    post:
      tags: [admin]
      operationId: uploadDataset
      summary: Upload labelled recordings (a manifest and CSV files) for retraining
      description: |
        Two shapes. `multipart/form-data`: a part named `manifest` (TOML or JSON, the manifest
        shape below) and one part per CSV file, each with a file name; the parts are streamed to
        disk, up to `--upload-limit-bytes` (256 MiB by default). `application/json`: the manifest
        (object or TOML text) and the CSV texts by file name, up to `--upload-json-limit-bytes`
        (32 MiB). A manifest entry's `file` names the uploaded file whose name is its last path
        component. Every CSV is parsed (a header row of channel names, then rows of finite
        numbers) and checked against its entry's channel mapping; any failure is a 422 naming
        the file and line, and leaves nothing stored.
      security: [{bearerAuth: []}]
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required: [manifest]
              properties:
                manifest:
                  type: string
                  description: The manifest, TOML or JSON text.
                files:
                  type: array
                  description: The CSV files (any part name; the file name matters).
                  items: {type: string, format: binary}
            encoding:
              manifest: {contentType: 'text/plain, application/toml, application/json'}
              files: {contentType: 'text/csv'}
          application/json:
            schema: {$ref: '#/components/schemas/DatasetUpload'}
            example:
              manifest:
                recordings:
                  - {file: h.csv, label: healthy, group: load_0}
                  - {file: b.csv, label: broken_tooth, group: load_0}
              files:
                h.csv: "a1,a2\n0.12,-0.4\n0.08,0.1\n"
                b.csv: "a1,a2\n0.31,-0.2\n-0.5,0.7\n"
      responses:
        '201':
          description: Stored.
          headers:
            Location:
              description: The dataset's URL.
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DatasetSummary'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '507': {$ref: '#/components/responses/InsufficientStorage'}
        '404': {$ref: '#/components/responses/NotFound'}
        '408': {$ref: '#/components/responses/BodyTimeout'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /admin/datasets/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      tags: [admin]
      operationId: getDataset
      summary: One dataset's summary
      security: [{bearerAuth: []}]
      responses:
        '200':
          description: The dataset.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DatasetSummary'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
    delete:
      tags: [admin]
      operationId: deleteDataset
      summary: Remove a dataset (409 while a job trains on it)
      security: [{bearerAuth: []}]
      responses:
        '200':
          description: Removed; the summary of what was removed.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/DatasetSummary'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '429': {$ref: '#/components/responses/TooManyAuthFailures'}
        '507': {$ref: '#/components/responses/InsufficientStorage'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {$ref: '#/components/responses/Conflict'}
        '503': {$ref: '#/components/responses/Unavailable'}
components:
  parameters:
    ModelName:
      name: model
      in: query
      required: false
      description: 'A model name (`default` when absent): 1 to 64 letters, digits, `_` or `-`.'
      schema: {type: string, pattern: '^[A-Za-z0-9_-]{1,64}$', example: default}
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
  responses:
    BadRequest:
      description: Empty body, malformed JSON, or a malformed query string.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unauthorized:
      description: Missing or wrong bearer token.
      headers:
        WWW-Authenticate:
          schema: {type: string}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    TooManyAuthFailures:
      description: 'Too many wrong admin tokens from this address within a minute (`too-many-auth-failures`, 10 per minute); retry after `Retry-After` seconds.'
      headers:
        Retry-After:
          schema: {type: integer}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    InsufficientStorage:
      description: The model directory's disk or quota is full (`insufficient-storage`); the detail is the OS error. Nothing was changed.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    NotFound:
      description: Unknown job, version or dataset, or the admin API is off (no token configured).
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    UnknownModel:
      description: No model is served under this name (`unknown-model`); the detail lists the names that are.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Conflict:
      description: A job is running already, the job has finished, the version file is corrupt or holds another version than its name, or a job trains on the dataset.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    BodyTimeout:
      description: The body stopped arriving (`--body-idle-timeout-s`) or was not complete in `--body-read-timeout-s` (`body-timeout`).
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    TooLarge:
      description: The body exceeds the configured limit.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    UnsupportedMediaType:
      description: The body is not application/json (or, for uploads, multipart/form-data).
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unprocessable:
      description: Well-formed JSON the server cannot use (wrong shape, unknown field, or input the model or simulator cannot take; `implausible-record` for samples beyond their quantity's physical bound, spikes that dominate a record, a dead channel, a stretch of held values or a clipped channel; `no-mesh-line` for a record whose shaft speed cannot be read from its mesh lines; `speed-drift` for a record whose speed changes within it more than order tracking can follow; `outside-training` for a record read more than 2 % outside the trained speeds, or most of whose windows lie outside the range the model was trained on at a given speed outside the trained speeds, or far outside it at any given speed, or one holding mesh harmonics folded by a converter without an anti-alias filter; `too-noisy` for a record too noisy to tell a healthy pinion from the model's shallowest crack, which reads as one of them); the detail says what is needed.
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Overloaded:
      description: The worker queue is full; retry after `Retry-After` seconds.
      headers:
        Retry-After:
          schema: {type: integer}
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
    Unavailable:
      description: Draining for shutdown, at the in-flight cap, over the request timeout, or the model directory refused a read or write (`storage-unavailable`, read-only, permission denied, I/O error; the detail is the OS error).
      content:
        application/problem+json:
          schema: {$ref: '#/components/schemas/Problem'}
  schemas:
    Problem:
      type: object
      description: RFC 9457 problem details.
      required: [type, title, status, detail]
      properties:
        type: {type: string, description: 'A URN `urn:gearbox-diag:problem:<kind>`, or `about:blank` for plain HTTP errors.'}
        title: {type: string}
        status: {type: integer, minimum: 400, maximum: 599}
        detail: {type: string}
        instance: {type: string, description: The request path.}
        request_id: {type: string, description: 'Same as the x-request-id response header.'}
    Quantity:
      type: string
      enum: [acceleration, velocity, displacement]
    ChannelRecord:
      type: object
      additionalProperties: false
      required: [name, quantity, unit, samples]
      properties:
        name: {type: string, example: pinion_y}
        quantity: {type: string, example: acceleration, description: 'The model''s quantity for its channels; `tachometer` for a once-per-revolution pulse channel (any unit), which gives the shaft speed.'}
        unit: {type: string, example: m/s^2}
        samples:
          description: 'The samples at the record''s rate: a JSON array of numbers, or the same doubles as base64 (standard alphabet, on one line, padding optional) of their little-endian IEEE-754 bytes, 8 per sample, which spares the server the parse of 17-digit numbers (the slowest stage of a 1 s record). Either form is checked the same way (finite, within the quantity''s bound). Responses (`/simulate`) always write the array.'
          oneOf:
            - type: array
              items: {type: number}
            - type: string
              format: byte
              example: mpmZmZmZuT8=
    DiagnoseRequest:
      type: object
      additionalProperties: false
      required: [channels]
      properties:
        sample_rate_hz: {type: number, nullable: true, example: 20000}
        shaft_speed_hz: {type: number, nullable: true, example: 30, description: 'Pinion shaft speed, Hz, if known (read from the record otherwise).'}
        channels:
          type: array
          items: {$ref: '#/components/schemas/ChannelRecord'}
    DiagnoseBatch:
      type: object
      additionalProperties: false
      required: [records]
      properties:
        records:
          type: array
          description: The whole body must fit in `--body-limit-bytes` (16 MiB by default, about 20 one-second records at 20 kHz), which binds long before the count limit.
          minItems: 1
          maxItems: 1000
          items: {$ref: '#/components/schemas/DiagnoseRequest'}
    DiagnoseBody:
      oneOf:
        - $ref: '#/components/schemas/DiagnoseRequest'
        - $ref: '#/components/schemas/DiagnoseBatch'
    Probabilities:
      type: object
      description: Calibrated probability of every class, by class name.
      additionalProperties: {type: number, minimum: 0, maximum: 1}
    WindowResult:
      type: object
      required: [index, verdict, class, crack_depth_mm, probabilities]
      properties:
        index: {type: integer, minimum: 0}
        start_s: {type: number, nullable: true}
        verdict: {type: string, enum: [healthy, cracked, anomalous]}
        class: {type: string}
        crack_depth_mm: {type: number}
        probabilities: {$ref: '#/components/schemas/Probabilities'}
        anomaly: {$ref: '#/components/schemas/Anomaly'}
    Anomaly:
      type: object
      description: 'A healthy-only model''s score (absent for a classifier). A window alarms when its score is above the threshold, a record when the median of its windows'' scores is.'
      required: [score, threshold, alarm]
      properties:
        score: {type: number, description: 'Anomaly score: higher is farther from the healthy data the model learnt.'}
        threshold: {type: number, description: 'The model''s alarm threshold, set on out-of-fold healthy windows for its target false-alarm rate.'}
        alarm: {type: boolean, description: '`score > threshold`.'}
        physics:
          type: object
          description: 'For an alarmed record of a model trained on a simulated gearbox with crack classes: whether the anomaly points the way a root crack of that gearbox moves the features (whitened cosine against the simulated cracks'' signatures, at least 0.8 to be consistent).'
          required: [consistent_with_root_crack, crack_depth_mm, cosine, summary]
          properties:
            consistent_with_root_crack: {type: boolean}
            crack_depth_mm: {type: number, nullable: true, description: 'The depth read off the best signature, mm (when consistent).'}
            cosine: {type: number, minimum: -1, maximum: 1}
            summary: {type: string, example: consistent with a root crack of about 2.6 mm}
    ModelRef:
      type: object
      required: [name, version]
      properties:
        name: {type: string}
        version: {type: string}
    ActiveModelRef:
      type: object
      required: [name, version, source]
      properties:
        name: {type: string}
        version: {type: string}
        source: {type: string, enum: [registry, embedded, bundled]}
    Timing:
      type: object
      required: [windows, feature_us, predict_us]
      properties:
        windows: {type: integer, minimum: 0}
        feature_us: {type: integer, minimum: 0}
        predict_us: {type: integer, minimum: 0}
    ShaftSpeed:
      type: object
      nullable: true
      description: The shaft speed the record was diagnosed at (`null` when the model uses none and none was given).
      required: [hz, source, given_hz]
      properties:
        hz: {type: number, description: 'The pinion shaft speed used, Hz (the mean over the channels, each refined to its mesh lines).'}
        source:
          type: string
          enum: [given, refined, estimated, tachometer]
          description: '`given`: the request''s, confirmed by the mesh lines; `refined`: the request''s, corrected by at most 0.5 %; `estimated`: read from the mesh lines (none given, or the given one farther off); `tachometer`: from the tachometer channel.'
        given_hz: {type: number, nullable: true, description: 'The request''s shaft_speed_hz, if any.'}
        drift:
          type: object
          description: 'Present when the speed drifted within the record (the mesh lines of its parts more than 0.3 % apart): the record was then averaged at uniform shaft angle (order tracking) and `hz` is its mean speed.'
          required: [parts, lowest_hz, highest_hz]
          properties:
            parts: {type: integer, description: 'Parts the record was cut into (up to four of at least 0.25 s).'}
            lowest_hz: {type: number, description: 'The slowest part''s speed, Hz.'}
            highest_hz: {type: number, description: 'The fastest part''s speed, Hz.'}
    DiagnoseResponse:
      type: object
      required: [verdict, class, crack_depth_mm, probabilities, windows, shaft_speed, model, timing]
      properties:
        verdict:
          type: string
          enum: [healthy, cracked, anomalous]
          description: '`healthy` or `cracked` from a classifier; `healthy` or `anomalous` from a healthy-only model, which has never seen a crack.'
        class: {type: string, description: 'The most probable class (a healthy-only model: the verdict).'}
        crack_depth_mm: {type: number, description: 'Estimated depth, mm (0 for a healthy verdict and from a healthy-only model).'}
        probabilities: {$ref: '#/components/schemas/Probabilities'}
        anomaly: {$ref: '#/components/schemas/Anomaly'}
        windows:
          type: array
          items: {$ref: '#/components/schemas/WindowResult'}
        shaft_speed: {$ref: '#/components/schemas/ShaftSpeed'}
        model: {$ref: '#/components/schemas/ModelRef'}
        timing: {$ref: '#/components/schemas/Timing'}
        warnings:
          type: array
          items: {type: string}
          description: 'Why the verdict may be less sure than its probabilities say, in words: the speed corrected or drifting, spikes, features outside the training range, a noisy record (starts `the record is noisy:`, below 22.5 dB SNR after averaging, 4 revolutions or more), a steady tone that is no shaft harmonic with 3 % of a channel''s power or more, taken out before the average (starts `channel `NAME` holds a steady tone near`; models that read the noise with lines capped, the default''s), channels ignored. Left out when there are none.'
        snr_db:
          type: number
          minimum: -60
          maximum: 120
          description: 'Estimated SNR per sample of the noisiest channel the model averaged, dB: its shaft-synchronous part over the rest (sensor noise, other shafts). 120 for a record without noise. Absent when the model averages no channel (no synchronous average, or a record under 1.2 revolutions).'
        averaged_snr_db:
          type: number
          minimum: -60
          maximum: 120
          description: 'The same channel''s SNR once averaged over the record''s R revolutions, dB: the per-sample one plus 10 log10(R / 0.9), what the features see. Below 22.5, over 4 revolutions or more, the record gets the noisy-record warning.'
    DiagnoseBatchResponse:
      type: object
      required: [results]
      properties:
        results:
          type: array
          items: {$ref: '#/components/schemas/DiagnoseResponse'}
    SimulateRequest:
      type: object
      additionalProperties: false
      properties:
        speed_hz: {type: number, default: 30, description: 'Input shaft speed, Hz (1 to 200).'}
        load_nm: {type: number, default: 48.8, description: 'Load torque, N m (0 to 2000).'}
        speed_profile:
          allOf: [{$ref: '#/components/schemas/SpeedProfile'}]
          nullable: true
          description: How the speed varies about speed_hz within the run (constant if absent; JSON body only).
        crack_depth_mm: {type: number, default: 0}
        crack_phase_rad: {type: number, default: 0, minimum: -1000, maximum: 1000}
        snr_db: {type: number, nullable: true}
        seed: {type: integer, minimum: 0, default: 0}
        duration_s: {type: number, nullable: true}
        transient_s: {type: number, default: 0.2}
        sample_rate_hz: {type: number, nullable: true}
        channels:
          nullable: true
          type: array
          items: {type: string, enum: [pinion_y, gear_y]}
        quantity:
          allOf: [{$ref: '#/components/schemas/Quantity'}]
          nullable: true
        gearbox:
          allOf: [{$ref: '#/components/schemas/GearboxDescription'}]
          nullable: true
          description: The gearbox to simulate (JSON body only); default the model's gearbox, else Table 1's.
        model: {type: string, pattern: '^[A-Za-z0-9_-]{1,64}$', description: 'The served model whose contract and gearbox fill in what the request leaves out (default `default`); also `?model=`.'}
    GearboxDescription:
      type: object
      additionalProperties: false
      description: 'A plant''s spur gearbox in drawing units (see gearboxes/ and the README''s "Your own gearbox"). Every field is optional; the defaults are the paper''s Table 1. Masses and inertias not given are derived as solid steel discs for a pair other than Table 1''s, damping values from damping_ratio; everything else not given is Table 1''s. Refused with 422: undercut, contact ratio below 1.1, a tip thinner than 0.2 modules, interference, values outside the design ranges below.'
      properties:
        name: {type: string, default: table1}
        pair:
          type: object
          additionalProperties: false
          properties:
            pinion_teeth: {type: integer, minimum: 1, maximum: 200, default: 19}
            gear_teeth: {type: integer, minimum: 1, maximum: 1000, default: 48}
            module_mm: {type: number, minimum: 0.2, maximum: 50}
            pressure_angle_deg: {type: number, minimum: 0, exclusiveMinimum: true, maximum: 45, default: 20}
            face_width_mm: {type: number, minimum: 0.5, maximum: 2000}
            addendum_coefficient: {type: number, minimum: 0, exclusiveMinimum: true, default: 1}
            dedendum_coefficient: {type: number, minimum: 0, exclusiveMinimum: true, default: 1.25}
        material:
          type: object
          additionalProperties: false
          properties:
            youngs_modulus_gpa: {type: number, minimum: 1, maximum: 1000}
            poisson_ratio: {type: number}
        bodies:
          type: object
          additionalProperties: false
          description: 'The 6-DOF parameters (SI units, names as in the simulator''s parameters); each is a number or null (derived or assumed).'
          properties:
            pinion_mass_kg: {type: number, nullable: true}
            gear_mass_kg: {type: number, nullable: true}
            pinion_inertia_kg_m2: {type: number, nullable: true}
            gear_inertia_kg_m2: {type: number, nullable: true}
            motor_inertia_kg_m2: {type: number, nullable: true}
            load_inertia_kg_m2: {type: number, nullable: true}
            input_coupling_stiffness_nm_per_rad: {type: number, nullable: true}
            output_coupling_stiffness_nm_per_rad: {type: number, nullable: true}
            input_coupling_damping_nms_per_rad: {type: number, nullable: true}
            output_coupling_damping_nms_per_rad: {type: number, nullable: true}
            pinion_bearing_stiffness_n_per_m: {type: number, nullable: true}
            gear_bearing_stiffness_n_per_m: {type: number, nullable: true}
            pinion_bearing_damping_ns_per_m: {type: number, nullable: true}
            gear_bearing_damping_ns_per_m: {type: number, nullable: true}
            mesh_damping_s: {type: number, nullable: true}
            damping_ratio: {type: number, nullable: true, minimum: 0, maximum: 1}
    SpeedProfile:
      description: >-
        constant; ramp (constant through the transient, then linear from speed_hz at the record's
        start to speed_hz (1 + relative_change) at its end); sinusoidal (speed_hz (1 +
        relative_amplitude sin(2 pi t / period_s + phase_rad)), t from the start of the transient).
      oneOf:
        - type: object
          additionalProperties: false
          required: [kind]
          properties:
            kind: {type: string, enum: [constant]}
        - type: object
          additionalProperties: false
          required: [kind, relative_change]
          properties:
            kind: {type: string, enum: [ramp]}
            relative_change: {type: number, minimum: -0.5, maximum: 0.5}
        - type: object
          additionalProperties: false
          required: [kind, relative_amplitude, period_s]
          properties:
            kind: {type: string, enum: [sinusoidal]}
            relative_amplitude: {type: number, minimum: 0, maximum: 0.5}
            period_s: {type: number, minimum: 0.01, maximum: 1000}
            phase_rad: {type: number, default: 0, minimum: -1000, maximum: 1000}
    Health:
      type: object
      required: [status]
      properties:
        status: {type: string, enum: [ok]}
    Ready:
      type: object
      required: [status, model]
      properties:
        status: {type: string, enum: [ready]}
        model: {$ref: '#/components/schemas/ModelRef'}
    ContractChannel:
      type: object
      required: [name, quantity, unit]
      properties:
        name: {type: string}
        quantity: {$ref: '#/components/schemas/Quantity'}
        unit: {type: string}
    InputContract:
      type: object
      required: [channels, window_samples, requires_shaft_speed, trained_speed_hz]
      properties:
        channels:
          type: array
          items: {$ref: '#/components/schemas/ContractChannel'}
        sample_rate_hz: {type: number, nullable: true}
        window_samples: {type: integer, minimum: 1}
        window_s: {type: number, nullable: true}
        requires_shaft_speed: {type: boolean}
        trained_speed_hz:
          type: array
          minItems: 2
          maxItems: 2
          items: {type: number}
    HealthyOnlySummary:
      type: object
      required: [scorer, threshold, target_false_alarm_rate, calibration_windows, calibration_folds, out_of_fold_false_alarm_rate, held_out]
      properties:
        scorer: {type: string, enum: [mahalanobis, trimmed_mahalanobis, one_class_svm]}
        threshold: {type: number}
        target_false_alarm_rate: {type: number, description: Configured share of healthy windows above the threshold.}
        calibration_windows: {type: integer, minimum: 0, description: Out-of-fold healthy training windows the threshold is the quantile of.}
        calibration_folds: {type: integer, minimum: 0}
        out_of_fold_false_alarm_rate: {type: number}
        held_out:
          type: object
          description: Rates on data the model was neither fitted nor calibrated on.
          required: [healthy_windows, healthy_records, window_false_alarm_rate, record_false_alarm_rate, faulty]
          properties:
            healthy_windows: {type: integer, minimum: 0}
            healthy_records: {type: integer, minimum: 0}
            window_false_alarm_rate: {type: number, nullable: true}
            record_false_alarm_rate: {type: number, nullable: true}
            faulty:
              type: array
              description: Every faulty class of the recipe, all its runs (none fitted on).
              items:
                type: object
                required: [class, crack_depth_mm, windows, records, window_detection_rate, record_detection_rate, window_auc]
                properties:
                  class: {type: string}
                  crack_depth_mm: {type: number, nullable: true}
                  windows: {type: integer, minimum: 0}
                  records: {type: integer, minimum: 0}
                  window_detection_rate: {type: number}
                  record_detection_rate: {type: number}
                  window_auc: {type: number, nullable: true}
        physics:
          type: object
          description: How often the physics second opinion was right at training (absent without simulated cracks).
          required: [signature_depths_mm, crack_records_alarmed, crack_called_consistent, crack_depth_mae_mm, other_anomalies]
          properties:
            signature_depths_mm: {type: array, items: {type: number}}
            crack_records_alarmed: {type: integer, minimum: 0}
            crack_called_consistent: {type: number, nullable: true}
            crack_depth_mae_mm: {type: number, nullable: true}
            other_anomalies:
              type: array
              description: Simulated healthy records anomalous for another reason (beyond the operating ranges; far more sensor noise).
              items:
                type: object
                required: [kind, records, records_alarmed, called_unlike]
                properties:
                  kind: {type: string}
                  records: {type: integer, minimum: 0}
                  records_alarmed: {type: integer, minimum: 0}
                  called_unlike: {type: number, nullable: true}
    ModelInfo:
      type: object
      required: [model, name, version, source, held_out_accuracy, kind, healthy_only, input_contract, metadata]
      properties:
        model: {type: string, description: 'The name it is served under (`?model=`).'}
        name: {type: string, description: 'The model''s own name (from its training configuration).'}
        version: {type: string}
        source: {type: string, enum: [registry, embedded, bundled]}
        held_out_accuracy: {type: number, description: 'Held-out window accuracy; for a healthy-only model the share of held-out healthy windows that did not alarm.'}
        kind: {type: string, enum: [classifier, healthy_only]}
        healthy_only:
          allOf: [{$ref: '#/components/schemas/HealthyOnlySummary'}]
          nullable: true
          description: A healthy-only model's threshold and rates (null for a classifier).
        input_contract: {$ref: '#/components/schemas/InputContract'}
        metadata:
          type: object
          description: Everything in the model file but the fitted numbers (classes, features, training summary, metrics).
          required: [name, version, created, format_version, classes, input_contract, selected_features, training, metrics]
          properties:
            name: {type: string}
            version: {type: string}
            created: {type: string}
            format_version: {type: integer}
            classes:
              type: array
              items:
                type: object
                required: [name]
                properties:
                  name: {type: string}
                  crack_depth_mm: {type: number, nullable: true, description: 'Absent for a fault of unknown extent (a measured broken tooth).'}
            input_contract: {$ref: '#/components/schemas/InputContract'}
            selected_features:
              type: array
              items: {type: string}
            training: {type: object}
            gearbox:
              type: object
              nullable: true
              description: 'The simulated gearbox resolved: pair and material in SI units, the 6-DOF parameters, provenance (each parameter given, derived or assumed_table1), contact_ratio, max_crack_depth_mm, mesh_order. Null for a model learnt from recordings.'
            metrics: {type: object}
    JobStatus:
      type: object
      required: [id, model, state, stage_progress, cancel_requested, submitted_at, elapsed_s, quality_gate, gate_margin, config, activated]
      properties:
        id: {type: string, format: uuid}
        model: {type: string, description: The model name the job trains for.}
        dataset: {type: string, description: The dataset it trains on (absent for simulated runs).}
        state: {type: string, enum: [running, succeeded, rejected, failed, cancelled]}
        stage: {type: string, enum: [reading, simulating, features, grid_search, selection, evaluating, gating, done]}
        stage_progress: {type: number, minimum: 0, maximum: 1}
        cancel_requested: {type: boolean}
        submitted_at: {type: string}
        finished_at: {type: string}
        elapsed_s: {type: number, minimum: 0}
        quality_gate: {type: number, description: 'The gate''s floor: record accuracy on the fresh gate runs.'}
        gate_margin: {type: number, description: How much worse than the active model the new one may be.}
        config: {type: object, description: 'The effective training configuration: the request laid over the recipe of the model it replaces (the active version of that name, else models/default.toml).'}
        model_version: {type: string}
        held_out_accuracy: {type: number}
        gate: {$ref: '#/components/schemas/GateReport'}
        activated: {type: boolean}
        report: {type: object, description: The training report of the learn module.}
        error: {type: string, description: Why the job failed or was not activated.}
    GateReport:
      type: object
      description: Champion against challenger on the same fresh runs (simulated models), or the floor on held-out windows (recordings models).
      required: [policy, runs, challenger, passed, failed]
      properties:
        policy:
          type: object
          required: [floor, margin]
          properties:
            floor: {type: number}
            margin: {type: number}
        runs: {type: integer, minimum: 0, description: Fresh runs; each is scored clean and at every SNR of the recipe.}
        challenger: {$ref: '#/components/schemas/GateScore'}
        champion: {$ref: '#/components/schemas/GateScore'}
        passed: {type: boolean}
        failed:
          type: array
          description: Every condition that failed, in words.
          items: {type: string}
        note: {type: string}
    GateScore:
      type: object
      required: [version, overall, by_class, by_snr, refused]
      properties:
        version: {type: string}
        overall: {$ref: '#/components/schemas/GateTally'}
        by_class:
          type: array
          items: {$ref: '#/components/schemas/GateTally'}
        by_snr:
          type: array
          items: {$ref: '#/components/schemas/GateTally'}
        refused: {type: integer, minimum: 0, description: Records the model's input contract refused (counted as wrong).}
    GateTally:
      type: object
      required: [name, records, correct, accuracy]
      properties:
        name: {type: string}
        records: {type: integer, minimum: 0}
        correct: {type: integer, minimum: 0}
        accuracy: {type: number, minimum: 0, maximum: 1}
    VersionEntry:
      type: object
      required: [version, size_bytes, active]
      properties:
        version: {type: string}
        name: {type: string}
        held_out_accuracy: {type: number}
        size_bytes: {type: integer, minimum: 0}
        modified: {type: string}
        active: {type: boolean}
        error: {type: string, description: Why the file does not load.}
    ModelList:
      type: object
      required: [active, embedded, versions, models]
      properties:
        active: {$ref: '#/components/schemas/ActiveModelRef'}
        embedded: {$ref: '#/components/schemas/ModelRef'}
        versions:
          type: array
          description: The versions of `default`.
          items: {$ref: '#/components/schemas/VersionEntry'}
        models:
          type: array
          items: {$ref: '#/components/schemas/NamedModel'}
    NamedModel:
      type: object
      required: [model, versions]
      properties:
        model: {type: string}
        active: {$ref: '#/components/schemas/ActiveModelRef'}
        fallback: {$ref: '#/components/schemas/ActiveModelRef'}
        versions:
          type: array
          items: {$ref: '#/components/schemas/VersionEntry'}
    ManifestEntry:
      type: object
      additionalProperties: false
      required: [file, label]
      properties:
        file: {type: string, description: 'The CSV file; matched to an uploaded file by its last path component.'}
        label: {type: string, example: healthy}
        sample_rate_hz: {type: number, description: Absent means unknown (per-sample units).}
        shaft_speed_hz: {type: number}
        group: {type: string, description: 'Operating-condition group (e.g. the load), for leave-one-group-out evaluation.'}
        channels:
          type: object
          description: CSV column -> channel name of the model's input contract (default every column as is).
          additionalProperties: {type: string}
    Manifest:
      type: object
      additionalProperties: false
      required: [recordings]
      properties:
        quantity: {type: string, default: acceleration}
        unit: {type: string, default: raw}
        recordings:
          type: array
          minItems: 1
          items: {$ref: '#/components/schemas/ManifestEntry'}
    DatasetUpload:
      type: object
      additionalProperties: false
      required: [manifest, files]
      properties:
        manifest:
          oneOf:
            - $ref: '#/components/schemas/Manifest'
            - {type: string, description: The manifest as TOML (or JSON) text.}
        files:
          type: object
          description: CSV text by file name.
          additionalProperties: {type: string}
    RecordingSummary:
      type: object
      required: [file, label, rows, channels]
      properties:
        file: {type: string}
        label: {type: string}
        group: {type: string}
        sample_rate_hz: {type: number}
        rows: {type: integer, minimum: 1}
        channels:
          type: array
          items: {type: string}
    DatasetSummary:
      type: object
      required: [id, created, files, rows, bytes, labels, recordings]
      properties:
        id: {type: string, format: uuid}
        created: {type: string}
        files: {type: integer, minimum: 1}
        rows: {type: integer, minimum: 1}
        bytes: {type: integer, minimum: 0}
        labels:
          type: object
          description: Recordings per label.
          additionalProperties: {type: integer, minimum: 1}
        recordings:
          type: array
          items: {$ref: '#/components/schemas/RecordingSummary'}
    RetrainRequest:
      type: object
      additionalProperties: false
      description: 'A patch over the recipe of the model the job would replace (the training configuration of the active version of that name, or models/default.toml for a new name) plus the target model name and an optional dataset. Every field is optional: an empty body retrains that recipe as it is; objects merge field by field, other values replace, null resets a field to the shipped default. See models/default.toml and docs/model.md for the meaning of the training fields.'
      properties:
        model: {type: string, description: 'The model name the new version is for (`default` if absent; the training `name` defaults to it).', example: plant-7}
        dataset: {type: string, description: 'An uploaded dataset id to train on (else simulated runs).'}
        name: {type: string}
        seed: {type: integer, minimum: 0}
        classes:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [name]
            properties:
              name: {type: string}
              crack_depth_mm: {type: number, nullable: true, description: 'Absent or null: a fault of unknown extent (recordings only).'}
              crack_depth_fraction: {type: number, nullable: true, description: 'The depth as a fraction (0 to 1) of the deepest root crack the gearbox''s pinion takes, instead of crack_depth_mm.'}
        runs_per_class: {type: integer, minimum: 0}
        held_out_fraction: {type: number}
        operating: {type: object}
        variation: {type: object}
        record_s: {type: number}
        transient_s: {type: number}
        window_s: {type: number}
        sample_rate_hz: {type: number}
        min_internal_rate_hz: {type: number}
        params: {type: string, enum: [table1, plausible_damping]}
        gearbox:
          allOf: [{$ref: '#/components/schemas/GearboxDescription'}]
          nullable: true
          description: The plant's gearbox (default Table 1's pair with `params`); its pinion's tooth count becomes features.pinion_teeth.
        sensors:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [name, signal]
            properties:
              name: {type: string}
              signal: {type: string}
        features: {type: object}
        svm: {type: object}
        selection: {type: object}
        depth: {type: object}
        report_pairs:
          type: array
          items:
            type: array
            minItems: 2
            maxItems: 2
            items: {type: string}
        healthy_only:
          type: object
          nullable: true
          additionalProperties: false
          description: 'Learn from healthy windows alone: fit on the healthy class''s training runs (or the healthy recordings of a dataset, which may hold no fault), answer `healthy` or `anomalous` with a score. The other classes only measure it. Null: a classifier.'
          properties:
            false_alarm_rate: {type: number, default: 0.01, description: 'Target share of healthy windows above the threshold, (0, 0.5].'}
            scorer: {type: string, enum: [mahalanobis, trimmed_mahalanobis, one_class_svm], default: mahalanobis}
            features:
              type: array
              items: {type: string}
              description: 'Features by their name after the channel (`stat.rms`), from every channel; empty: all the feature sets produce. Default: stat.rms, stat.kurtosis, stat.crest_factor, stat.peak_to_peak.'
            nu: {type: number, default: 0.02, description: 'One-class SVM: share of training windows allowed outside, (0, 1].'}
            folds: {type: integer, default: 5, description: 'Folds by run or recording group for the out-of-fold scores (2 to 20).'}
