openapi: 3.0.3
# The contract of tetrapacsd's REST API. Every (method, path) here is a line of server/http.c's
# route table and the reverse; tests/integration/api_contract.sh checks both sets are equal and
# calls every operation on a real server, checking that each answer's status is listed here, that
# its JSON body validates against the schema of that status and that the documented headers are
# there. docs/api-results.md explains the same routes for people.
info:
  title: tetrapacs REST API
  version: 0.1.0
  description: |
    Jobs that compute a segmentation mask and a tetrahedral mesh of a stored DICOM series, and the
    files they produce. Plain HTTP listens on loopback by default (`http_bind`, default
    `127.0.0.1:8080`; HTTPS with `http_tls_cert` and `http_tls_key`).

    Access control (`http_auth`, default `token`): every operation but `/health` (and `/metrics`
    unless `metrics_auth` is `token`) needs `Authorization: Bearer <token>`, a token made with
    `tetrapacsd token create --role read|admin`. A `read` token may `GET` and `HEAD`; an `admin`
    token may also `POST` and `DELETE`. No valid token: **401** `unauthorized` with
    `WWW-Authenticate` (`components/responses/Unauthorized`); a read token on a `POST` or `DELETE`:
    **403** `forbidden`. A revoked token is refused within about a second. With `http_auth` `none`
    every operation is open and neither is answered.

    Every answer with a body is JSON except the files. Every error is the `Error` object,
    `{"error": {"code": "...", "message": "..."}}`: `code` is a short stable word for programs
    (the values each answer may carry are listed with it), `message` a sentence for people.

    Rules that hold for every path, outside any one operation:

    - `HEAD` is answered wherever `GET` is: the same status and headers, no body (a `HEAD` of a
      mask or mesh that does not exist yet creates its job like a `GET`).
    - Another method on a known path: **405** `method_not_allowed` with `Allow` listing the
      path's methods (`GET, HEAD` for each `GET`); see `components/responses/MethodNotAllowed`.
    - A path that is no route (a trailing slash included): **404** `not_found`
      (`components/responses/NoSuchRoute`).
    - Without a valid token (`http_auth` `token`), an unknown path under `/api/` and another
      method on a protected path answer **401** like the operations, so that the routes are not
      revealed (a path outside `/api/` stays 404); with one, 404 and 405 as above. The check
      comes before the body is read.
    - A request body over 1 MiB is refused with **413** `payload_too_large` on any path, before
      the body is read when `Content-Length` announces it (listed on the one operation that reads
      a body, `POST /api/v1/series/{uid}/jobs`).
    - Requests that are not HTTP at all (a malformed request line, headers beyond
      libmicrohttpd's connection memory, a 20 KB URL) are refused by libmicrohttpd itself with
      its own 400/413/414/431 and a short HTML body, before any route is looked at.
    - **500** `internal` (out of memory) can answer any operation.
    - **503** `unavailable`: the job queue or the index cannot be read (any route but `/health`,
      which answers its own 503).
servers:
  - url: http://127.0.0.1:8080
    description: the default http_bind and http_port
security:
  - bearerAuth: []
tags:
  - name: health
  - name: jobs
  - name: results
  - name: query
  - name: viewer

paths:
  /api/v1/health:
    get:
      tags: [health]
      operationId: getHealth
      security: []  # open, also with http_auth token
      summary: Whether the service is up (monitoring; the tests wait for it)
      responses:
        "200":
          description: The index takes writes.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Health"}
        "503":
          description: |
            The index takes no writes (`status` is `error`, `error` says why), or its counts cannot be
            read (an `Error`, code `unavailable`).
          content:
            application/json:
              schema:
                anyOf:
                  - allOf:
                      - {$ref: "#/components/schemas/Health"}
                      - {properties: {status: {enum: [error]}}, required: [error]}
                  - {$ref: "#/components/schemas/Error"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/schedule:
    get:
      tags: [jobs]
      operationId: getSchedule
      summary: The prefetch scheduler's view (docs/scheduler.md)
      description: |
        The policy and the scheduler's clock; today's day type and its 96 bins of 15 minutes in
        the configured time zone (the call-peak model's mean and upper calls per bin, whether each
        is a peak bin, the calls counted today); the reservation (slots kept for on-demand work
        now), the measured share of calls that found no result, the next predicted peak, the
        measured service times; the queue by class, and its first jobs with their urgency,
        requested time and deadline. Published by the server after each model update (every 15
        scheduler minutes); 503 before the first.
      responses:
        "200":
          description: The latest view.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Schedule"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/metrics:
    get:
      tags: [health]
      operationId: getMetrics
      security: [{}, {bearerAuth: []}]  # open; a read token when metrics_auth is token
      summary: The process's metrics, in the Prometheus text exposition format 0.0.4
      description: |
        Every metric family of tetrapacsd (names begin with `tetrapacs_`; the list and their meanings
        are in docs/api.md), each with its `# HELP` and `# TYPE` lines, also before it has a sample.
        Counters and histograms count from the process's start; the job gauges are read from the
        queue at the scrape. Open by default; a read token when `metrics_auth` is `token`.
      responses:
        "200":
          description: The exposition (Content-Type `text/plain; version=0.0.4; charset=utf-8`).
          content:
            text/plain:
              schema: {type: string}
        "401": {$ref: "#/components/responses/Unauthorized"}  # only when metrics_auth is token
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/series/{uid}/jobs:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    post:
      tags: [jobs]
      operationId: postJob
      summary: Queue a job for (series, profile, params), or join the active one
      description: |
        The queue keeps one active (queued or running) job per (series, profile, params); params
        are compared in their canonical text (keys sorted). A job for the same key already
        active is joined (`"joined": true`), else a new one is queued (class `on-demand`) and
        the worker pool woken. `POST` also retries a result whose last job failed.
      requestBody:
        required: true
        description: |
          Read as JSON whatever `Content-Type` says. Only the keys of proto/job.schema.json's
          `params` for the profile; their canonical text must be under 2048 characters.
        content:
          application/json:
            schema: {$ref: "#/components/schemas/JobRequest"}
            example: {profile: ct-organ, params: {seed_mm: [93.26, -109.39, -786.5], mesh: {edge_mm: 0}}}
      responses:
        "202":
          description: "The job, new or joined. No `Retry-After`: follow `Location`."
          headers:
            Location: {$ref: "#/components/headers/Location"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobAccepted"}
        "400":
          description: |
            `invalid_uid`: the path's UID; `invalid_json`: not JSON (the message says at which byte
            the parser stopped); `invalid_body`: not an object, no string `profile`, an unknown
            top-level field; `unknown_profile`; `invalid_params`: the message names the field
            (`params.seed_mm: ...`).
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {$ref: "#/components/schemas/CodesPostJob400"}
        "404":
          description: No such series (code `unknown_series`).
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [unknown_series]}}}}}
        "409":
          description: The series is still receiving instances (until `stable_age_s` after its last one).
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [series_receiving]}}}}}
        "413":
          description: A body over 1 MiB (1048576 bytes); refused before reading it when `Content-Length` says so.
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [payload_too_large]}}}}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/series/{uid}/results:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [results]
      operationId: getResults
      summary: The state of every profile of the series that has a job or a result
      responses:
        "200":
          description: "One entry per profile with a job or a result (none: an empty list)."
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Results"}
        "400": {$ref: "#/components/responses/InvalidUid"}
        "404": {$ref: "#/components/responses/UnknownSeries"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/series/{uid}/mask:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [results]
      operationId: getMask
      summary: The segmentation mask (gzip'd NIfTI-1 with the series' geometry), or where its job stands
      description: |
        The file of the last successful job of (series, profile), whatever its params; without
        one, the job of (series, profile, params `{}`) is created or joined (202). A series still
        receiving gets its job too: it stays `queued` until the series is stable. A `GET` never
        recreates a failed job (422); `POST .../jobs` retries it. Conditional and range requests
        follow RFC 9110: `If-None-Match` (strong and weak tags, lists, `*`) before
        `If-Modified-Since`; one `Range` (`a-b`, `a-`, `-n`; several ranges answer the whole
        file, a malformed one is ignored); `If-Range` with the ETag (strong comparison) or the
        exact `Last-Modified`.
      parameters:
        - {$ref: "#/components/parameters/Profile"}
        - {$ref: "#/components/parameters/IfNoneMatch"}
        - {$ref: "#/components/parameters/IfModifiedSince"}
        - {$ref: "#/components/parameters/Range"}
        - {$ref: "#/components/parameters/IfRange"}
      responses:
        "200":
          description: The whole file, sent from its descriptor.
          headers: &fileHeaders
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Content-Disposition: {$ref: "#/components/headers/ContentDisposition"}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
            X-Tetrapacs-Degraded: {$ref: "#/components/headers/Degraded"}
          content:
            application/gzip:
              schema: {type: string, format: binary}
        "202": &resultAccepted
          description: |
            No result yet: the job of (series, profile, `{}`), created (class `on-demand`) or
            joined (an `auto` one is raised to `on-demand`). Poll this URL or `Location`.
          headers:
            Location: {$ref: "#/components/headers/Location"}
            Retry-After: {$ref: "#/components/headers/RetryAfter5"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobAccepted"}
        "206":
          description: One range of the file.
          headers: &partialHeaders
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Content-Disposition: {$ref: "#/components/headers/ContentDisposition"}
            Content-Range: {$ref: "#/components/headers/ContentRange"}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
            X-Tetrapacs-Degraded: {$ref: "#/components/headers/Degraded"}
          content:
            application/gzip:
              schema: {type: string, format: binary}
        "304": &notModified
          description: |
            `If-None-Match` matches the ETag, or (without `If-None-Match`) `If-Modified-Since` is at
            or after `Last-Modified`. No body; its `Content-Length` is the 200's (RFC 9110 8.6).
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
            X-Tetrapacs-Degraded: {$ref: "#/components/headers/Degraded"}
        "400": &resultBadRequest
          description: |
            `invalid_uid`; `missing_profile` (`?profile=` absent or empty); `unknown_profile`;
            `params_required`: no result and the profile cannot run without params (`ct-organ`
            needs `seed_mm`: `POST .../jobs` with them).
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, missing_profile, unknown_profile, params_required]}}}}}
        "404": {$ref: "#/components/responses/UnknownSeries"}
        "416": &rangeUnsatisfiable
          description: A range with no byte inside the file (`bytes=size-`, `bytes=-0`, any range of an empty file).
          headers:
            Content-Range: {$ref: "#/components/headers/ContentRangeUnsatisfied"}
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
            X-Tetrapacs-Degraded: {$ref: "#/components/headers/Degraded"}
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [range_not_satisfiable]}}}}}
        "422": &resultJobFailed
          description: |
            No result and the last job of (series, profile, `{}`) failed: the message has the reason,
            the body the job, `Location` names it.
          headers:
            Location: {$ref: "#/components/headers/Location"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobFailed"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": &resultInternal
          description: |
            `unsafe_path`: the result row names a path this server never serves (outside `results/`,
            a `.` or `..` component, a symbolic link on the way); `internal`: out of memory.
          headers:
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
            X-Tetrapacs-Degraded: {$ref: "#/components/headers/Degraded"}
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [unsafe_path, internal]}}}}}
        "503": &resultUnavailable
          description: |
            `result_replaced` (with `Retry-After: 1`): the file is missing or not of the row's size,
            being replaced by a new result at that moment; `unavailable`: the job queue cannot be read.
          headers:
            Retry-After:
              description: "`1`, with `result_replaced` only"
              schema: {type: integer, enum: [1]}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
            X-Tetrapacs-Degraded: {$ref: "#/components/headers/Degraded"}
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [result_replaced, unavailable]}}}}}

  /api/v1/series/{uid}/mesh:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [results]
      operationId: getMesh
      summary: The tetrahedral mesh (VTK XML UnstructuredGrid, .vtu), or where its job stands
      description: As the mask (`getMask`), with the mesh file.
      parameters:
        - {$ref: "#/components/parameters/Profile"}
        - {$ref: "#/components/parameters/IfNoneMatch"}
        - {$ref: "#/components/parameters/IfModifiedSince"}
        - {$ref: "#/components/parameters/Range"}
        - {$ref: "#/components/parameters/IfRange"}
      responses:
        "200":
          description: The whole file, sent from its descriptor.
          headers: *fileHeaders
          content:
            application/vnd.vtk.vtu:
              schema: {type: string, format: binary}
        "202": *resultAccepted
        "206":
          description: One range of the file.
          headers: *partialHeaders
          content:
            application/vnd.vtk.vtu:
              schema: {type: string, format: binary}
        "304": *notModified
        "400": *resultBadRequest
        "404": {$ref: "#/components/responses/UnknownSeries"}
        "416": *rangeUnsatisfiable
        "422": *resultJobFailed
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": *resultInternal
        "503": *resultUnavailable

  /api/v1/series/{uid}/volume:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [results]
      operationId: getVolume
      summary: The series' volume (NIfTI-1 .nii.gz, int16 or float32) kept with a result, or where its job stands
      description: |
        As the mask (`getMask`), with the job's `volume.nii.gz`: the series as the worker loaded it
        (Hounsfield units for CT, before the profile's preprocessing), on the mask's grid with the
        same sform, so a viewer lays the mask on it voxel for voxel. Every job writes it.
      parameters:
        - {$ref: "#/components/parameters/Profile"}
        - {$ref: "#/components/parameters/IfNoneMatch"}
        - {$ref: "#/components/parameters/IfModifiedSince"}
        - {$ref: "#/components/parameters/Range"}
        - {$ref: "#/components/parameters/IfRange"}
      responses:
        "200":
          description: The whole file, sent from its descriptor.
          headers: *fileHeaders
          content:
            application/gzip:
              schema: {type: string, format: binary}
        "202": *resultAccepted
        "206":
          description: One range of the file.
          headers: *partialHeaders
          content:
            application/gzip:
              schema: {type: string, format: binary}
        "304": *notModified
        "400": *resultBadRequest
        "404": {$ref: "#/components/responses/UnknownSeries"}
        "416": *rangeUnsatisfiable
        "422": *resultJobFailed
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": *resultInternal
        "503": *resultUnavailable

  /:
    get:
      tags: [viewer]
      operationId: getViewer
      security: []  # open: the page holds no patient data; its API calls send the token
      summary: The web viewer's page (index.html of viewer_dir; docs/viewer.md)
      parameters:
        - {$ref: "#/components/parameters/IfNoneMatch"}
      responses:
        "200":
          description: "`index.html`, with a Content-Security-Policy of `default-src 'self'`."
          headers: &viewerHeaders
            ETag: {$ref: "#/components/headers/ViewerETag"}
            Cache-Control: {$ref: "#/components/headers/ViewerCacheControl"}
          content:
            text/html:
              schema: {type: string}
        "304": &viewerNotModified
          description: "`If-None-Match` matches the ETag. No body."
          headers: *viewerHeaders
        "404": &viewerMissing
          description: "`viewer_missing`: no viewer bundle in viewer_dir (built without npm); `not_found`: no such file."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [viewer_missing, not_found]}}}}}

  /assets/{name}:
    get:
      tags: [viewer]
      operationId: getViewerAsset
      security: []
      summary: A file of the viewer's assets/ (scripts, styles)
      description: |
        Only regular files directly under `assets/` (no symbolic link, no hidden name). A name with a
        content hash (`main-XXXXXXXX.js`) is sent `Cache-Control: public, max-age=31536000,
        immutable`, any other `no-cache`.
      parameters:
        - name: name
          in: path
          required: true
          schema: {type: string, pattern: '^[^./][^/]*$'}
        - {$ref: "#/components/parameters/IfNoneMatch"}
      responses:
        "200":
          description: The file.
          headers: *viewerHeaders
          content:
            text/javascript:
              schema: {type: string}
            text/css:
              schema: {type: string}
        "304": *viewerNotModified
        "404": *viewerMissing

  /api/v1/jobs:
    get:
      tags: [jobs]
      operationId: listJobs
      summary: Jobs, newest first
      parameters:
        - name: state
          in: query
          description: Only jobs in this state (empty = any).
          schema: {$ref: "#/components/schemas/JobState"}
        - name: series
          in: query
          description: Only the jobs of this series (empty = any).
          schema: {$ref: "#/components/schemas/Uid"}
        - name: limit
          in: query
          schema: {type: integer, minimum: 1, maximum: 1000, default: 100}
      responses:
        "200":
          description: The jobs.
          content:
            application/json:
              schema:
                type: object
                additionalProperties: false
                required: [jobs]
                properties:
                  jobs:
                    type: array
                    maxItems: 1000
                    items: {$ref: "#/components/schemas/Job"}
        "400":
          description: "`invalid_query`: `state` not one of the five, `limit` not an integer 1..1000; `invalid_uid`: `series`."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_query, invalid_uid]}}}}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/jobs/{id}:
    parameters:
      - {$ref: "#/components/parameters/JobId"}
    get:
      tags: [jobs]
      operationId: getJob
      summary: One job
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/InvalidId"}
        "404": {$ref: "#/components/responses/NoSuchJob"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}
    delete:
      tags: [jobs]
      operationId: cancelJob
      summary: Cancel a job
      description: |
        A queued job is cancelled at once; a running one gets `cancel_requested: true` and becomes
        `cancelled` when the pool has killed its worker; a finished one is left as it is.
      responses:
        "200":
          description: The job after the request.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/InvalidId"}
        "404": {$ref: "#/components/responses/NoSuchJob"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/studies:
    get:
      tags: [query]
      operationId: listStudies
      summary: Studies matching DICOM-style filters, newest StudyDate first, paged
      description: |
        Matching as DICOM's (PS3.4 C.2.2.2): an empty value or `*` matches everything; `*` matches
        any run of characters and `?` one; every other character only itself (`%`, `_`, `[` and a
        quote are plain characters). `PatientName` matches ASCII case-insensitively, the others
        exactly. Filters combine (and). The answer is cached until the next write to the index.
      parameters:
        - {name: PatientID, in: query, schema: {type: string, maxLength: 255}, description: "(0010,0020) with `*` and `?`."}
        - {name: PatientName, in: query, schema: {type: string, maxLength: 255}, description: "(0010,0010) with `*` and `?`, case-insensitive (ASCII)."}
        - name: StudyDate
          in: query
          description: "`YYYYMMDD`, `YYYYMMDD-YYYYMMDD`, `-YYYYMMDD` or `YYYYMMDD-` (inclusive, real dates, start <= end); an open start leaves out studies without a date."
          schema: {type: string, pattern: '^([0-9]{8}|[0-9]{8}-[0-9]{8}|-[0-9]{8}|[0-9]{8}-)?$'}
        - {name: Modality, in: query, schema: {type: string, maxLength: 255}, description: "A study with at least one series of this modality (`*` and `?`)."}
        - {name: AccessionNumber, in: query, schema: {type: string, maxLength: 255}, description: "(0008,0050) with `*` and `?`."}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0, maximum: 1000000000, default: 0}}
      responses:
        "200":
          description: One page of the matching studies and their number.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/StudyList"}
        "400": {$ref: "#/components/responses/InvalidQuery"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/studies/{uid}:
    parameters:
      - {$ref: "#/components/parameters/StudyUid"}
    get:
      tags: [query]
      operationId: getStudy
      summary: One study, as the study list shows it
      responses:
        "200":
          description: The study.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Study"}
        "400": &studyBadRequest
          description: "`invalid_uid`; `unknown_parameter` (this route takes no query parameter)."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, unknown_parameter]}}}}}
        "404": {$ref: "#/components/responses/UnknownStudy"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/studies/{uid}/series:
    parameters:
      - {$ref: "#/components/parameters/StudyUid"}
    get:
      tags: [query]
      operationId: listStudySeries
      summary: The series of a study by SeriesNumber (absent last), then UID
      responses:
        "200":
          description: The series.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SeriesList"}
        "400": *studyBadRequest
        "404": {$ref: "#/components/responses/UnknownStudy"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/series/{uid}:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [query]
      operationId: getSeries
      summary: One series with its geometry and the state of each profile's result
      description: |
        The geometry is computed from the index rows of the series' instances at each request:
        `dims` [Columns, Rows, slices] and `spacing_mm` [column, row, slice] in the order of the
        worker's volume (`i` along a row), `pixel_spacing` as DICOM has it ([row, column]), the
        slice spacing as the mean step between adjacent positions along the slice normal. It is
        `null` when the rows cannot give it, and `geometry_unknown` says why (instances indexed
        before schema version 5 have no pixel spacing and orientation; mixed sizes or
        orientations; no positions).
      responses:
        "200":
          description: The series.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/SeriesDetail"}
        "400": &seriesBadRequest
          description: "`invalid_uid`; `unknown_parameter` (this route takes no query parameter)."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, unknown_parameter]}}}}}
        "404": {$ref: "#/components/responses/UnknownSeries"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/series/{uid}/instances:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [query]
      operationId: listInstances
      summary: The instances of a series by InstanceNumber (absent last), then UID, paged
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 10000, default: 1000}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0, maximum: 1000000000, default: 0}}
      responses:
        "200":
          description: One page of the instances and their number.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/InstanceList"}
        "400":
          description: "`invalid_uid`; `invalid_query` (limit or offset, named in the message); `unknown_parameter`."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, invalid_query, unknown_parameter]}}}}}
        "404": {$ref: "#/components/responses/UnknownSeries"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/instances/{uid}:
    parameters:
      - {$ref: "#/components/parameters/SopUid"}
    get:
      tags: [query]
      operationId: getInstance
      summary: One instance as the index holds it (its series, number, position, spacing, orientation, file size and hash)
      responses:
        "200":
          description: The instance.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/InstanceDetail"}
        "400":
          description: "`invalid_uid` (a malformed SOP Instance UID); `unknown_parameter`."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, unknown_parameter]}}}}}
        "404": {$ref: "#/components/responses/UnknownInstance"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/instances/{uid}/file:
    parameters:
      - {$ref: "#/components/parameters/SopUid"}
    get:
      tags: [query]
      operationId: getInstanceFile
      summary: The stored DICOM file of an instance, as received
      description: |
        The file the index row names (below the data directory's `dicom/`, opened without
        following a symbolic link, its size checked against the row); never a path from the
        request. Conditional and range requests as for a mask (RFC 9110).
      parameters:
        - {$ref: "#/components/parameters/IfNoneMatch"}
        - {$ref: "#/components/parameters/IfModifiedSince"}
        - {$ref: "#/components/parameters/Range"}
        - {$ref: "#/components/parameters/IfRange"}
      responses:
        "200":
          description: The whole file (Last-Modified is when it was received).
          headers: &dicomHeaders
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Content-Disposition: {$ref: "#/components/headers/ContentDispositionDicom"}
          content:
            application/dicom:
              schema: {type: string, format: binary}
        "206":
          description: One range of the file.
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Content-Disposition: {$ref: "#/components/headers/ContentDispositionDicom"}
            Content-Range: {$ref: "#/components/headers/ContentRange"}
          content:
            application/dicom:
              schema: {type: string, format: binary}
        "304":
          description: "`If-None-Match` matches the ETag, or `If-Modified-Since` is at or after `Last-Modified`."
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
        "400":
          description: "`invalid_uid` (a malformed SOP Instance UID); `unknown_parameter`."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, unknown_parameter]}}}}}
        "404": {$ref: "#/components/responses/UnknownInstance"}
        "416":
          description: A range with no byte inside the file.
          headers:
            Content-Range: {$ref: "#/components/headers/ContentRangeUnsatisfied"}
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [range_not_satisfiable]}}}}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500":
          description: "`unsafe_path`: the row names a path this server never serves (outside `dicom/`, `..`, a symbolic link); `internal`: out of memory."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [unsafe_path, internal]}}}}}
        "503":
          description: "`file_replaced`: the file is missing or not of its row's size (being replaced), with Retry-After 1; `unavailable`: the index cannot be read."
          headers:
            Retry-After:
              description: "`1`, with `file_replaced` only"
              schema: {type: integer, enum: [1]}
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [file_replaced, unavailable]}}}}}

  /api/v1/series/{uid}/report:
    parameters:
      - {$ref: "#/components/parameters/SeriesUid"}
    get:
      tags: [query]
      operationId: getReport
      summary: The report of a profile's result (the worker's report.json)
      description: |
        What the job's worker wrote beside the mask and the mesh: the job, the params used, the
        input series, the volume's geometry, per-stage timings, the segmentation's figures (AOM
        where a reference exists) and the mesh's quality histograms. Served as a file of the
        result, with its ETag; a stale result's report is served, flagged.
      parameters:
        - {$ref: "#/components/parameters/Profile"}
        - {$ref: "#/components/parameters/IfNoneMatch"}
        - {$ref: "#/components/parameters/IfModifiedSince"}
      responses:
        "200":
          description: The report (JSON; its fields are the worker's, see docs/jobs.md).
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            Accept-Ranges: {$ref: "#/components/headers/AcceptRanges"}
            Content-Disposition: {$ref: "#/components/headers/ContentDispositionReport"}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
          content:
            application/json:
              schema: {type: object}
        "304":
          description: "`If-None-Match` matches the ETag, or `If-Modified-Since` is at or after `Last-Modified`."
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
            Last-Modified: {$ref: "#/components/headers/LastModified"}
            Cache-Control: {$ref: "#/components/headers/CacheControl"}
            X-Tetrapacs-Stale: {$ref: "#/components/headers/Stale"}
        "400":
          description: "`invalid_uid`; `missing_profile`; `unknown_profile`; `unknown_parameter`."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [invalid_uid, missing_profile, unknown_profile, unknown_parameter]}}}}}
        "404":
          description: "`unknown_series`; `no_result`: the profile has no result for the series (or the result has no report)."
          content:
            application/json:
              schema:
                allOf:
                  - {$ref: "#/components/schemas/Error"}
                  - {properties: {error: {properties: {code: {enum: [unknown_series, no_result]}}}}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}
components:
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
      bearerFormat: '"tp_" and 43 base64url characters (tetrapacsd token create)'
      description: |
        A token of `tetrapacsd token create --role read|admin`, shown once; the server keeps only
        its SHA-256. `read`: GET and HEAD; `admin`: every method. The scheme's name in any case.

  parameters:
    SeriesUid:
      name: uid
      in: path
      required: true
      description: "A Series Instance UID (malformed: 400 `invalid_uid`)."
      schema: {$ref: "#/components/schemas/Uid"}
    StudyUid:
      name: uid
      in: path
      required: true
      description: "A Study Instance UID (malformed: 400 `invalid_uid`)."
      schema: {$ref: "#/components/schemas/Uid"}
    SopUid:
      name: uid
      in: path
      required: true
      description: "A SOP Instance UID (malformed: 400 `invalid_uid`)."
      schema: {$ref: "#/components/schemas/Uid"}
    JobId:
      name: id
      in: path
      required: true
      description: A job id, a positive integer of at most 18 digits (else 400 `invalid_id`).
      schema: {type: integer, minimum: 1, maximum: 999999999999999999}
    Profile:
      name: profile
      in: query
      required: true
      description: The result's profile (absent or empty 400 `missing_profile`, unknown 400 `unknown_profile`).
      schema: {$ref: "#/components/schemas/Profile"}
    IfNoneMatch:
      name: If-None-Match
      in: header
      description: 'Entity tags (`"..."`, `W/"..."`, a list) or `*`: 304 when one matches (weak comparison).'
      schema: {type: string}
    IfModifiedSince:
      name: If-Modified-Since
      in: header
      description: An HTTP date (IMF-fixdate, RFC 850 or asctime); ignored when If-None-Match is present.
      schema: {type: string}
    Range:
      name: Range
      in: header
      description: "`bytes=a-b`, `bytes=a-` or `bytes=-n` (one range)."
      schema: {type: string}
    IfRange:
      name: If-Range
      in: header
      description: The ETag (strong comparison) or the exact Last-Modified; anything else serves the whole file.
      schema: {type: string}

  headers:
    ViewerETag:
      required: true
      description: The file's size and modification time (a strong tag of the viewer's files).
      schema: {type: string, pattern: '^"v[0-9a-f]+-[0-9a-f]+"$'}
    ViewerCacheControl:
      required: true
      description: "`no-cache` for index.html and unhashed names; hashed asset names never change."
      schema: {type: string, enum: [no-cache, "public, max-age=31536000, immutable"]}
    WWWAuthenticate:
      required: true
      description: '`Bearer realm="tetrapacs"`, with `, error="invalid_token"` when a token was sent (RFC 6750).'
      schema: {type: string, pattern: '^Bearer realm="tetrapacs"(, error="invalid_token")?$'}
    Location:
      required: true
      description: The job, `/api/v1/jobs/{id}`.
      schema: {type: string, pattern: "^/api/v1/jobs/[1-9][0-9]*$"}
    RetryAfter5:
      required: true
      description: Seconds before asking again.
      schema: {type: integer, enum: [5]}
    ETag:
      required: true
      description: The XXH3-128 of the file's bytes, as the result row holds it (a strong tag).
      schema: {type: string, pattern: '^"[0-9a-f]{32}"$'}
    LastModified:
      required: true
      description: When the result was committed (IMF-fixdate).
      schema: {type: string, pattern: "^(Mon|Tue|Wed|Thu|Fri|Sat|Sun), [0-9]{2} (Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec) [0-9]{4} [0-9]{2}:[0-9]{2}:[0-9]{2} GMT$"}
    CacheControl:
      required: true
      description: A cache may keep the file but must revalidate (a result is replaced when recomputed).
      schema: {type: string, enum: [no-cache]}
    AcceptRanges:
      required: true
      schema: {type: string, enum: [bytes]}
    ContentDisposition:
      required: true
      description: '`attachment; filename="<uid>_<profile>_mask.nii.gz"` (or `_mesh.vtu`, `_volume.nii.gz`).'
      schema: {type: string, pattern: '^attachment; filename="[0-9.]+_[a-z-]+_(mask\.nii\.gz|mesh\.vtu|volume\.nii\.gz)"$'}
    ContentDispositionDicom:
      required: true
      description: '`attachment; filename="<SOPInstanceUID>.dcm"`.'
      schema: {type: string, pattern: '^attachment; filename="[0-9.]+\.dcm"$'}
    ContentDispositionReport:
      required: true
      description: '`attachment; filename="<uid>_<profile>_report.json"`.'
      schema: {type: string, pattern: '^attachment; filename="[0-9.]+_[a-z-]+_report\.json"$'}
    ContentRange:
      required: true
      description: "`bytes first-last/size`."
      schema: {type: string, pattern: "^bytes [0-9]+-[0-9]+/[0-9]+$"}
    ContentRangeUnsatisfied:
      required: true
      description: "`bytes */size`."
      schema: {type: string, pattern: "^bytes \\*/[0-9]+$"}
    Stale:
      required: false
      description: |
        `1` on a stale result: a late instance arrived after it was computed, its recomputation is
        queued. Absent otherwise. Sent with every answer about an existing result (the file, 206,
        304, 416, and the 500 and 503 of its file).
      schema: {type: string, enum: ["1"]}
    Degraded:
      required: false
      description: "`1` when the mesh fell back to a lower quality stage (the job's `degraded`). Absent otherwise."
      schema: {type: string, enum: ["1"]}
    Allow:
      required: true
      description: The path's methods, `GET, HEAD` for each GET.
      schema: {type: string, pattern: "^[A-Z]+(, [A-Z]+)*$"}

  responses:
    Unauthorized:
      description: |
        No `Authorization: Bearer` token, or one that is malformed, unknown or revoked (code
        `unauthorized`).
      headers:
        WWW-Authenticate: {$ref: "#/components/headers/WWWAuthenticate"}
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [unauthorized]}}}}}
    Forbidden:
      description: A valid token whose role may not use this method (a `read` token on a `POST` or `DELETE`; code `forbidden`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [forbidden]}}}}}
    Internal:
      description: Out of memory (code `internal`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [internal]}}}}}
    Unavailable:
      description: The job queue or the index cannot be read (code `unavailable`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [unavailable]}}}}}
    InvalidUid:
      description: A malformed Series Instance UID (code `invalid_uid`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [invalid_uid]}}}}}
    UnknownSeries:
      description: No such series (code `unknown_series`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [unknown_series]}}}}}
    UnknownStudy:
      description: No such study (code `unknown_study`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [unknown_study]}}}}}
    UnknownInstance:
      description: No such instance (code `unknown_instance`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [unknown_instance]}}}}}
    InvalidQuery:
      description: |
        `invalid_query`: a bad value (a date that is no date or a reversed range, limit or offset
        out of range, a value too long or with a control character), the parameter named first
        in the message; `unknown_parameter`: a query parameter the route does not take (named).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [invalid_query, unknown_parameter]}}}}}
    InvalidId:
      description: A job id that is not a positive integer of at most 18 digits (code `invalid_id`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [invalid_id]}}}}}
    NoSuchJob:
      description: No such job (code `not_found`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [not_found]}}}}}
    # The two answers outside any operation (see info.description).
    MethodNotAllowed:
      description: Another method on a known path (code `method_not_allowed`).
      headers:
        Allow: {$ref: "#/components/headers/Allow"}
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [method_not_allowed]}}}}}
    NoSuchRoute:
      description: A path that is no route (code `not_found`).
      content:
        application/json:
          schema:
            allOf:
              - {$ref: "#/components/schemas/Error"}
              - {properties: {error: {properties: {code: {enum: [not_found]}}}}}

  schemas:
    Uid:
      description: A DICOM UID as the server accepts it (server/uid.c) - digits and dots, no empty component.
      type: string
      minLength: 1
      maxLength: 64
      pattern: '^[0-9]+(\.[0-9]+)*$'
    Profile:
      description: proto/jobspec.h's profiles.
      type: string
      enum: [ct-bone, ct-organ, mr-brain, generic]
    JobState:
      type: string
      enum: [queued, running, done, failed, cancelled]
    Timestamp:
      description: UTC, ISO 8601 with milliseconds.
      type: string
      pattern: '^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}\.[0-9]{3}Z$'

    Error:
      type: object
      additionalProperties: false
      required: [error]
      properties:
        error:
          type: object
          additionalProperties: false
          required: [code, message]
          properties:
            code: {type: string, pattern: "^[a-z_]+$", description: a short stable word for programs}
            message: {type: string, minLength: 1, description: a sentence for people}
        job:
          description: Only with 422 `job_failed`, the failed job.
          allOf: [{$ref: "#/components/schemas/Job"}]
    JobFailed:
      allOf:
        - {$ref: "#/components/schemas/Error"}
        - required: [job]
          properties:
            error: {properties: {code: {enum: [job_failed]}}}
            job: {properties: {state: {enum: [failed]}}}
    CodesPostJob400:
      properties:
        error: {properties: {code: {enum: [invalid_uid, invalid_json, invalid_body, unknown_profile, invalid_params]}}}

    Health:
      type: object
      additionalProperties: false
      required: [status, version, aet, studies, series, instances, free_disk_mb, uptime_s]
      properties:
        status: {type: string, enum: [ok, error], description: "`error`: the index takes no writes (503)"}
        error: {type: string, description: why the index takes no writes (with status error only)}
        version: {type: string, description: proto/version.h}
        aet: {type: string, description: the DICOM AE title}
        studies: {type: integer, minimum: 0}
        series: {type: integer, minimum: 0}
        instances: {type: integer, minimum: 0}
        free_disk_mb: {type: integer, minimum: -1, description: free space of the data directory's file system; -1 unknown}
        uptime_s: {type: integer, minimum: 0, description: whole seconds since tetrapacsd started}
        jobs:
          description: The job queue, jobs by state (absent when it cannot be read).
          type: object
          additionalProperties: false
          required: [queued, running, done, failed, cancelled]
          properties:
            queued: {type: integer, minimum: 0}
            running: {type: integer, minimum: 0}
            done: {type: integer, minimum: 0}
            failed: {type: integer, minimum: 0}
            cancelled: {type: integer, minimum: 0}

    Schedule:
      type: object
      additionalProperties: false
      required: [policy, clock, date, day_type, bin_minutes, bin_now, mean, upper, peak, today, reservation,
                 service_s, calls, queue]
      properties:
        policy: {type: string, enum: [peak-aware, fifo, priority]}
        clock:
          type: object
          additionalProperties: false
          required: [now, speed, virtual, timezone]
          properties:
            now: {type: string, format: date-time, description: the scheduler's time (virtual with clock_start)}
            speed: {type: number, minimum: 0, description: scheduler seconds per real second}
            virtual: {type: boolean}
            timezone: {type: string, description: 'the configured zone; "" = the system''s'}
        date: {type: string, format: date, description: today in the time zone}
        day_type: {type: string, enum: [weekday, saturday, sunday], description: holidays are sunday}
        bin_minutes: {type: integer, enum: [15]}
        bin_now: {type: integer, minimum: 0, maximum: 95}
        mean: {type: array, minItems: 96, maxItems: 96, items: {type: number, minimum: 0}, description: calls per bin (posterior mean)}
        upper: {type: array, minItems: 96, maxItems: 96, items: {type: number, minimum: 0}, description: calls per bin (upper quantile)}
        peak: {type: array, minItems: 96, maxItems: 96, items: {type: boolean}}
        today: {type: array, minItems: 96, maxItems: 96, items: {type: number, minimum: 0}, description: calls counted today so far}
        reservation:
          type: object
          additionalProperties: false
          required: [slots, reserved, by_bin, od_share, next_peak]
          properties:
            slots: {type: integer, minimum: 1}
            reserved: {type: integer, minimum: 0, description: slots kept for on-demand work now}
            by_bin:
              type: array
              minItems: 96
              maxItems: 96
              description: the reservation planned for each 15-minute bin of today from the forecast; null for bins already past
              items: {type: integer, minimum: 0, nullable: true}
            od_share: {type: number, minimum: 0, maximum: 1}
            next_peak: {type: string, format: date-time, nullable: true}
        service_s: {type: object, additionalProperties: {type: number, minimum: 0}, description: mean service time per profile, scheduler seconds}
        calls:
          type: object
          additionalProperties: false
          required: [read, counted]
          properties:
            read: {type: integer, minimum: 0}
            counted: {type: integer, minimum: 0}
        queue:
          type: object
          additionalProperties: false
          required: [queued, running, jobs]
          properties:
            queued: {$ref: "#/components/schemas/ScheduleClasses"}
            running: {$ref: "#/components/schemas/ScheduleClasses"}
            jobs:
              description: |
                The running jobs, then the queued ones: on-demand first, then by deadline (none
                last), then the oldest; at most 100 (the counts above are of all of them).
              type: array
              maxItems: 100
              items: {$ref: "#/components/schemas/ScheduleJob"}
    ScheduleJob:
      type: object
      additionalProperties: false
      required: [id, series_uid, profile, class, state, urgency, created_at, wanted_at, deadline]
      properties:
        id: {type: integer, minimum: 1}
        series_uid: {$ref: "#/components/schemas/Uid"}
        profile: {$ref: "#/components/schemas/Profile"}
        class: {type: string, enum: [on-demand, auto]}
        state: {type: string, enum: [queued, running]}
        urgency: {$ref: "#/components/schemas/Urgency"}
        created_at: {$ref: "#/components/schemas/Timestamp"}
        wanted_at: {$ref: "#/components/schemas/WantedAt"}
        deadline: {$ref: "#/components/schemas/Deadline"}
    Urgency:
      description: |
        The study's Requested Procedure Priority (0040,1003) as ingest read it, or HIGH from a
        C-STORE Priority (0000,0700) HIGH when the images carry none; null when they carry none
        or a value that is not a defined term (docs/scheduler.md).
      type: string
      nullable: true
      enum: [STAT, HIGH, ROUTINE, MEDIUM, LOW]
    WantedAt:
      description: |
        The study's requested time, the Scheduled Procedure Step Start Date and Time
        (0040,0002)/(0040,0003) read in the dataset's Timezone Offset From UTC (0008,0201) or the
        configured time zone; null when the images carry none or one that cannot be read. It is
        the hospital's wall clock, so on the scheduler's clock.
      type: string
      nullable: true
      allOf: [{$ref: "#/components/schemas/Timestamp"}]
    Deadline:
      description: |
        The deadline the peak-aware policy orders the job by, on the scheduler's clock (virtual
        with clock_start): the requested time, or the start of the next predicted peak after the
        job was queued; STAT the time it was queued; HIGH at most an hour after. Null while the
        scheduler orders the job by none: an on-demand job (served first, the oldest first), a
        job that is neither queued nor running, another policy, or before the scheduler's first
        view.
      type: string
      nullable: true
      allOf: [{$ref: "#/components/schemas/Timestamp"}]
    ScheduleClasses:
      type: object
      additionalProperties: false
      required: [on-demand, auto]
      properties:
        on-demand: {type: integer, minimum: 0}
        auto: {type: integer, minimum: 0}

    Params:
      description: |
        The client's parameters: proto/job.schema.json's `params` (jobspec_check_params), copied
        without `$ref`s. `seed_mm` is required for profile `ct-organ` (see `JobRequest`) and for
        method `region`.
      type: object
      additionalProperties: false
      properties:
        seed_mm:
          description: seed point in patient LPS millimetres
          type: array
          minItems: 3
          maxItems: 3
          items: {type: number, minimum: -1000000, maximum: 1000000}
        method:
          description: a baseline in the profile's place (segment --method)
          type: string
          enum: [lbf, lbf-const, kmeans, fcm, kfcm, flicm, aco, mrf, otsu, kapur, fwe, cheng, region, watershed, graphcut]
        lbf:
          description: the LBF overrides of `tetrapacs-worker segment`
          type: object
          additionalProperties: false
          properties:
            sigma: {type: number, minimum: 0.1, maximum: 50, description: "--sigma, mm"}
            lambda: {type: number, minimum: 0.000001, maximum: 100, description: "--lambda (both fits)"}
            nu: {type: number, minimum: 0, maximum: 10000}
            mu: {type: number, minimum: 0, maximum: 10}
            tau0: {type: number, minimum: 0, maximum: 10, description: 0 = the stability bound}
            eps: {type: number, minimum: 0.1, maximum: 2.5}
            max_iter: {type: integer, minimum: 0, maximum: 10000}
            conv_tol: {type: number, minimum: 0, maximum: 1}
            conv_window: {type: integer, minimum: 1, maximum: 1000}
            fit_prior: {type: number, minimum: 0, maximum: 1}
            fit_shrink: {type: number, minimum: 0, maximum: 10}
            coarse: {type: boolean, description: false = --no-coarse}
        mesh:
          description: the options of `tetrapacs-worker mesh`, with its ranges
          type: object
          additionalProperties: false
          properties:
            label: {type: integer, minimum: 0, maximum: 255, description: 0 = every non-zero voxel}
            edge_mm: {type: number, minimum: 0, maximum: 1000, description: "remeshing target; 0 keeps the marching-tetrahedra surface; absent = 2 x the smallest voxel spacing"}
            radius_edge: {type: number, minimum: 0, maximum: 100}
            min_dihedral: {type: number, minimum: 0, maximum: 30}
            max_steiner: {type: integer, minimum: 1, maximum: 1000000000, description: cap on added points; a quality stage that reaches it leaves a degraded mesh}
            clean:
              description: the mask's cleaning before meshing; each key replaces the profile's threshold (mesh --no-clean, --min-component-mm3, --no-fill, --close-mm, --open-mm, --max-piece-mm3)
              type: object
              additionalProperties: false
              properties:
                enabled: {type: boolean, description: false = the mask meshed as it is}
                min_component_mm3: {type: number, minimum: 0, maximum: 1000000000}
                fill_cavities: {type: boolean}
                close_mm: {type: number, minimum: 0, maximum: 50, description: 0 = no closing}
                open_mm: {type: number, minimum: 0, maximum: 50, description: 0 = no opening}
                max_piece_mm3: {type: number, minimum: 0, maximum: 1000000000}
      anyOf:
        - not: {required: [method], properties: {method: {enum: [region, watershed, graphcut]}}}
        - required: [seed_mm]

    JobRequest:
      description: The body of `POST .../jobs`.
      type: object
      additionalProperties: false
      required: [profile]
      properties:
        profile: {$ref: "#/components/schemas/Profile"}
        params:
          description: optional (absent or null = `{}`)
          type: object
          nullable: true
          allOf: [{$ref: "#/components/schemas/Params"}]
      anyOf:
        - properties: {profile: {enum: [ct-bone, mr-brain, generic]}}
        - required: [params]
          properties:
            profile: {enum: [ct-organ]}
            params: {type: object, required: [seed_mm]}

    Progress:
      type: object
      additionalProperties: false
      required: [stage, fraction]
      properties:
        stage: {type: string, nullable: true, description: "the worker's stage (volume, segment, surface, remesh, ...); null before the first"}
        fraction: {type: number, minimum: 0, maximum: 1}

    Job:
      type: object
      additionalProperties: false
      required: [id, series_uid, profile, params, state, class, attempts, progress, created_at, started_at,
                 finished_at, next_try_at, exit_status, reason, degraded, cancel_requested, urgency,
                 wanted_at, deadline, links]
      properties:
        id: {type: integer, minimum: 1}
        series_uid: {$ref: "#/components/schemas/Uid"}
        profile: {$ref: "#/components/schemas/Profile"}
        params:
          description: the canonical params (keys sorted), `{}` for the defaults
          allOf: [{$ref: "#/components/schemas/Params"}]
        state: {$ref: "#/components/schemas/JobState"}
        class: {type: string, enum: [on-demand, auto], description: "`on-demand`: a client asked; `auto`: queued when the series became stable"}
        attempts: {type: integer, minimum: 0}
        progress:
          description: "`fraction` is 1 once done"
          allOf: [{$ref: "#/components/schemas/Progress"}]
        created_at: {$ref: "#/components/schemas/Timestamp"}
        started_at: {type: string, nullable: true, allOf: [{$ref: "#/components/schemas/Timestamp"}]}
        finished_at: {type: string, nullable: true, allOf: [{$ref: "#/components/schemas/Timestamp"}]}
        next_try_at: {type: string, nullable: true, allOf: [{$ref: "#/components/schemas/Timestamp"}], description: set while a retry waits its back-off}
        exit_status: {type: integer, nullable: true, description: "the worker's last (proto/errors.md; 128+N for signal N)"}
        reason: {type: string, nullable: true, description: why it failed or was retried}
        degraded: {type: boolean}
        cancel_requested: {type: boolean}
        urgency:
          description: the series' urgency when the job was queued
          allOf: [{$ref: "#/components/schemas/Urgency"}]
        wanted_at:
          description: the series' requested time when the job was queued
          allOf: [{$ref: "#/components/schemas/WantedAt"}]
        deadline: {$ref: "#/components/schemas/Deadline"}
        links:
          type: object
          additionalProperties: false
          required: [self, results, mask, mesh]
          properties:
            self: {type: string, pattern: "^/api/v1/jobs/[1-9][0-9]*$"}
            results: {type: string, pattern: '^/api/v1/series/[0-9.]+/results$'}
            mask: {type: string, pattern: '^/api/v1/series/[0-9.]+/mask\?profile=[a-z-]+$'}
            mesh: {type: string, pattern: '^/api/v1/series/[0-9.]+/mesh\?profile=[a-z-]+$'}
        joined:
          type: boolean
          description: only in a 202's answer - true when an active job of the same key was joined
    JobAccepted:
      allOf:
        - {$ref: "#/components/schemas/Job"}
        - required: [joined]

    ResultFile:
      type: object
      additionalProperties: false
      required: [kind, size, hash, url]
      properties:
        kind: {type: string, enum: [mask, mesh, report, volume]}
        size: {type: integer, minimum: 0}
        hash: {type: string, pattern: "^[0-9a-f]{32}$", description: XXH3-128 of the file (the ETag)}
        url: {type: string, nullable: true, description: where it is served (null for the report)}
    Result:
      type: object
      additionalProperties: false
      required: [job_id, created_at, stale, degraded, files]
      properties:
        job_id: {type: integer, minimum: 1}
        created_at: {$ref: "#/components/schemas/Timestamp"}
        stale: {type: boolean}
        degraded: {type: boolean}
        files:
          type: array
          maxItems: 4
          items: {$ref: "#/components/schemas/ResultFile"}
    ProfileState:
      description: |
        `job` is the active (queued or running) job if there is one, else the newest; `progress`
        is there whenever that job is running (also for a stale result being recomputed).
      type: object
      additionalProperties: false
      required: [profile, state]
      properties:
        profile: {$ref: "#/components/schemas/Profile"}
        state: {type: string, enum: [done, stale, queued, running, failed, none]}
        progress: {$ref: "#/components/schemas/Progress"}
        reason: {type: string, description: why the last job failed (state failed)}
        job: {$ref: "#/components/schemas/Job"}
        result: {$ref: "#/components/schemas/Result"}
      anyOf:
        - {properties: {state: {enum: [done, stale]}}, required: [result]}
        - {properties: {state: {enum: [queued]}}, required: [job]}
        - {properties: {state: {enum: [running]}}, required: [job, progress]}
        - {properties: {state: {enum: [failed]}}, required: [job, reason]}
        - {properties: {state: {enum: [none]}}, required: [job]}
    Results:
      type: object
      additionalProperties: false
      required: [series_uid, series_state, profiles]
      properties:
        series_uid: {$ref: "#/components/schemas/Uid"}
        series_state: {type: string, enum: [receiving, stable]}
        profiles:
          type: array
          items: {$ref: "#/components/schemas/ProfileState"}

    # ---- finding studies, series and instances (server/api_studies.c, api_series.c, api_instances.c) ----
    Study:
      type: object
      additionalProperties: false
      required: [StudyInstanceUID, PatientID, PatientName, StudyDate, StudyDescription, AccessionNumber,
                 ModalitiesInStudy, NumberOfStudyRelatedSeries, NumberOfStudyRelatedInstances, url]
      properties:
        StudyInstanceUID: {$ref: "#/components/schemas/Uid"}
        PatientID: {type: string}
        PatientName: {type: string, description: "as stored, components separated by ^"}
        StudyDate: {type: string, pattern: '^([0-9]{8})?$', description: "YYYYMMDD, \"\" if absent"}
        StudyDescription: {type: string}
        AccessionNumber: {type: string}
        ModalitiesInStudy: {type: array, items: {type: string}, description: the distinct modalities of its series, sorted}
        NumberOfStudyRelatedSeries: {type: integer, minimum: 0}
        NumberOfStudyRelatedInstances: {type: integer, minimum: 0}
        url: {type: string, pattern: '^/api/v1/studies/[0-9.]+$'}
    StudyList:
      type: object
      additionalProperties: false
      required: [studies, total, limit, offset, more]
      properties:
        studies: {type: array, items: {$ref: "#/components/schemas/Study"}}
        total: {type: integer, minimum: 0, description: the number of all matching studies}
        limit: {type: integer, minimum: 1}
        offset: {type: integer, minimum: 0}
        more: {type: boolean, description: studies follow this page}
    Series:
      type: object
      additionalProperties: false
      required: [SeriesInstanceUID, StudyInstanceUID, Modality, SeriesDescription, SeriesNumber,
                 NumberOfSeriesRelatedInstances, state, last_instance_at, url]
      properties: &seriesProperties
        SeriesInstanceUID: {$ref: "#/components/schemas/Uid"}
        StudyInstanceUID: {$ref: "#/components/schemas/Uid"}
        Modality: {type: string}
        SeriesDescription: {type: string}
        SeriesNumber: {type: integer, nullable: true}
        NumberOfSeriesRelatedInstances: {type: integer, minimum: 0}
        state: {type: string, enum: [receiving, stable], description: "stable: no new instance for stable_age_s"}
        last_instance_at: {$ref: "#/components/schemas/Timestamp"}
        url: {type: string, pattern: '^/api/v1/series/[0-9.]+$'}
    SeriesList:
      type: object
      additionalProperties: false
      required: [StudyInstanceUID, series]
      properties:
        StudyInstanceUID: {$ref: "#/components/schemas/Uid"}
        series: {type: array, items: {$ref: "#/components/schemas/Series"}}
    Geometry:
      type: object
      additionalProperties: false
      required: [dims, rows, columns, slices, pixel_spacing, slice_spacing, spacing_mm, uniform, orientation, normal, frame]
      properties:
        dims: {type: array, items: {type: integer, minimum: 1}, minItems: 3, maxItems: 3, description: "[Columns, Rows, slices]"}
        rows: {type: integer, minimum: 1}
        columns: {type: integer, minimum: 1}
        slices: {type: integer, minimum: 1}
        pixel_spacing: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: "(0028,0030): [row, column] mm"}
        slice_spacing: {type: number, nullable: true, description: mean step between adjacent slices along the normal (mm); null with one slice}
        spacing_mm: {type: array, nullable: true, items: {type: number}, minItems: 3, maxItems: 3, description: "[column, row, slice] mm"}
        uniform: {type: boolean, description: every step within 1 % of the mean}
        orientation: {type: array, items: {type: number}, minItems: 6, maxItems: 6, description: "(0020,0037): row then column direction"}
        normal: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
        frame: {type: string, enum: [LPS]}
    ResultState:
      type: object
      additionalProperties: false
      required: [state, job_id]
      properties:
        state: {type: string, enum: [none, queued, running, ready, failed, stale]}
        job_id: {type: integer, nullable: true, description: the active job, else the newest}
        reason: {type: string, description: why the last job failed (state failed)}
        report: {type: string, pattern: '^/api/v1/series/[0-9.]+/report\?profile=[a-z-]+$', description: "with a result (ready, stale)"}
        degraded: {type: boolean, description: "with a result (ready, stale): its mesh is degraded, dihedral angles outside [18, 160] degrees or a quality stage that fell back; the report says why"}
    SeriesDetail:
      type: object
      additionalProperties: false
      required: [SeriesInstanceUID, StudyInstanceUID, Modality, SeriesDescription, SeriesNumber,
                 NumberOfSeriesRelatedInstances, state, last_instance_at, url, geometry, geometry_unknown,
                 urgency, wanted_at, results, instances_url]
      properties:
        <<: *seriesProperties
        geometry:
          nullable: true
          allOf: [{$ref: "#/components/schemas/Geometry"}]
        geometry_unknown: {type: string, nullable: true, description: why geometry is null (null when it is known)}
        urgency:
          description: the urgency the series' images carry (the last instance that carried one set it)
          allOf: [{$ref: "#/components/schemas/Urgency"}]
        wanted_at:
          description: the requested time the series' images carry (likewise)
          allOf: [{$ref: "#/components/schemas/WantedAt"}]
        results:
          type: object
          description: one entry per profile of proto/jobspec.h
          additionalProperties: false
          required: [ct-bone, ct-organ, mr-brain, generic]
          properties:
            ct-bone: {$ref: "#/components/schemas/ResultState"}
            ct-organ: {$ref: "#/components/schemas/ResultState"}
            mr-brain: {$ref: "#/components/schemas/ResultState"}
            generic: {$ref: "#/components/schemas/ResultState"}
        instances_url: {type: string}
    Instance:
      type: object
      additionalProperties: false
      required: [SOPInstanceUID, InstanceNumber, ImagePositionPatient, size, hash, url]
      properties:
        SOPInstanceUID: {$ref: "#/components/schemas/Uid"}
        InstanceNumber: {type: integer, nullable: true}
        ImagePositionPatient: {type: array, nullable: true, items: {type: number}, minItems: 3, maxItems: 3}
        size: {type: integer, minimum: 0, description: bytes of the stored file}
        hash: {type: string, pattern: '^[0-9a-f]{32}([0-9a-f]{32})?$', description: the stored file's content hash (the file's ETag)}
        url: {type: string, pattern: '^/api/v1/instances/[0-9.]+/file$'}
    InstanceDetail:
      type: object
      additionalProperties: false
      required: [SOPInstanceUID, SeriesInstanceUID, InstanceNumber, ImagePositionPatient, Rows, Columns, PixelSpacing,
                 ImageOrientationPatient, size, hash, received_at, url]
      properties:
        SOPInstanceUID: {$ref: "#/components/schemas/Uid"}
        SeriesInstanceUID: {$ref: "#/components/schemas/Uid"}
        InstanceNumber: {type: integer, nullable: true}
        ImagePositionPatient: {type: array, nullable: true, items: {type: number}, minItems: 3, maxItems: 3}
        Rows: {type: integer, nullable: true}
        Columns: {type: integer, nullable: true}
        PixelSpacing: {type: array, nullable: true, items: {type: number}, minItems: 2, maxItems: 2, description: "null in rows indexed before schema version 5"}
        ImageOrientationPatient: {type: array, nullable: true, items: {type: number}, minItems: 6, maxItems: 6, description: "null in rows indexed before schema version 5"}
        size: {type: integer, minimum: 0}
        hash: {type: string, pattern: '^[0-9a-f]{32}([0-9a-f]{32})?$'}
        received_at: {$ref: "#/components/schemas/Timestamp"}
        url: {type: string, pattern: '^/api/v1/instances/[0-9.]+/file$'}
    InstanceList:
      type: object
      additionalProperties: false
      required: [SeriesInstanceUID, instances, total, limit, offset, more]
      properties:
        SeriesInstanceUID: {$ref: "#/components/schemas/Uid"}
        instances: {type: array, items: {$ref: "#/components/schemas/Instance"}}
        total: {type: integer, minimum: 0}
        limit: {type: integer, minimum: 1}
        offset: {type: integer, minimum: 0}
        more: {type: boolean}
