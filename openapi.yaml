openapi: 3.1.0
info:
  title: mapmae
  description: 'Map prediction for robot navigation: a masked autoencoder inpaints the unseen parts of top-down maps (RGB, semantic, binary, ROS occupancy grids), estimates per-pixel uncertainty, and plans with the prediction.'
  license:
    name: Apache-2.0
  version: 0.1.0
paths:
  /health:
    get:
      tags:
      - probe
      summary: 'Readiness: 200 only after the warm-up forward and until shutdown begins.'
      operationId: health
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
        '503':
          description: warming up or shutting down
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /info:
    get:
      tags:
      - probe
      summary: The served model (id, checksum, licence, config), the limits and the version.
      operationId: info
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Info'
  /live:
    get:
      tags:
      - probe
      summary: 'Liveness: 200 while the process serves HTTP.'
      operationId: live
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
  /metrics:
    get:
      tags:
      - probe
      summary: Prometheus text exposition.
      operationId: metrics
      responses:
        '200':
          description: Prometheus text format
          content:
            text/plain: {}
  /v1/inpaint:
    post:
      tags:
      - predict
      summary: Predict the unknown part of a map.
      operationId: inpaint
      parameters:
      - name: modality
        in: query
        description: rgb | semantic | binary | occupancy (default).
        required: false
        schema:
          type: string
      - name: mask
        in: query
        description: 'A mask in query form: `fov_rings:2`, `visible:1,2,3`, `masked:0,13`, `grid:<rows>`, `unknown_cells`.'
        required: false
        schema:
          type: string
      - name: fov_rings
        in: query
        description: Shortcut for `mask=fov_rings:N` (1..=3).
        required: false
        schema:
          type: integer
          minimum: 0
      - name: threshold
        in: query
        description: Known-pixel fraction for a patch to be visible, (0, 1].
        required: false
        schema:
          type: number
          format: float
      - name: palette
        in: query
        description: Comma-separated `#rrggbb` semantic palette.
        required: false
        schema:
          type: string
      - name: output
        in: query
        description: |-
          What a bare-image answer contains: composite (default), prediction, labels; for
          /v1/uncertainty: heatmap (default) or mean.
        required: false
        schema:
          type: string
      - name: n
        in: query
        description: Uncertainty samples (2..=32).
        required: false
        schema:
          type: integer
          minimum: 0
      - name: sigma
        in: query
        description: Uncertainty noise, unit pixel range (0, 0.5].
        required: false
        schema:
          type: number
          format: float
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          format: int64
          minimum: 0
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MapRequest'
          image/png:
            schema:
              type: array
              items:
                type: integer
                format: int32
                minimum: 0
        required: true
      responses:
        '200':
          description: prediction (JSON, or image/png for a bare-image request)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/InpaintResponse'
        '400':
          description: malformed body or image
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: body over the payload limit
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: unsupported content type
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid mask, palette, parameters or map size
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: overloaded; see Retry-After
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: not ready or shutting down
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          description: request timed out
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/occupancy/predict:
    post:
      tags:
      - predict
      summary: 'ROS in, ROS out: the same OccupancyGrid (or map_server pair) with unknown cells predicted.'
      operationId: occupancy
      requestBody:
        description: a nav_msgs/OccupancyGrid JSON, or {occupancy_grid | map_server, mask, threshold, thresholds}
        content:
          application/json:
            schema:
              type: object
        required: true
      responses:
        '200':
          description: the grid with unknown cells predicted (same header and info)
          content:
            application/json:
              schema:
                type: object
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/plan/explore:
    post:
      tags:
      - plan
      summary: 'One multi-robot exploration step: a distinct target per robot under the chosen strategy.'
      operationId: explore
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ExploreRequest'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExploreResponse'
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: zero or too many robots, robot in a wall, footprint larger than the map, bad parameters
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/plan/navigate:
    post:
      tags:
      - plan
      summary: |-
        One navigation step: plan to the goal on the known (and optionally predicted) map and say
        how far to move now.
      operationId: navigate
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/NavigateRequest'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/NavigateResponse'
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: robot in a wall, goal outside the map, no path, bad parameters
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/uncertainty:
    post:
      tags:
      - predict
      summary: 'Per-pixel uncertainty: variance of n predictions on noise-perturbed inputs.'
      operationId: uncertainty
      parameters:
      - name: modality
        in: query
        description: rgb | semantic | binary | occupancy (default).
        required: false
        schema:
          type: string
      - name: mask
        in: query
        description: 'A mask in query form: `fov_rings:2`, `visible:1,2,3`, `masked:0,13`, `grid:<rows>`, `unknown_cells`.'
        required: false
        schema:
          type: string
      - name: fov_rings
        in: query
        description: Shortcut for `mask=fov_rings:N` (1..=3).
        required: false
        schema:
          type: integer
          minimum: 0
      - name: threshold
        in: query
        description: Known-pixel fraction for a patch to be visible, (0, 1].
        required: false
        schema:
          type: number
          format: float
      - name: palette
        in: query
        description: Comma-separated `#rrggbb` semantic palette.
        required: false
        schema:
          type: string
      - name: output
        in: query
        description: |-
          What a bare-image answer contains: composite (default), prediction, labels; for
          /v1/uncertainty: heatmap (default) or mean.
        required: false
        schema:
          type: string
      - name: n
        in: query
        description: Uncertainty samples (2..=32).
        required: false
        schema:
          type: integer
          minimum: 0
      - name: sigma
        in: query
        description: Uncertainty noise, unit pixel range (0, 0.5].
        required: false
        schema:
          type: number
          format: float
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          format: int64
          minimum: 0
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MapRequest'
          image/png:
            schema:
              type: array
              items:
                type: integer
                format: int32
                minimum: 0
        required: true
      responses:
        '200':
          description: variance map (JSON, or a heatmap PNG for a bare-image request)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/UncertaintyResponse'
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
components:
  schemas:
    CellXY:
      type: object
      required:
      - x
      - y
      properties:
        x:
          type: integer
          minimum: 0
        y:
          type: integer
          minimum: 0
    Coords:
      type: string
      description: |-
        Which way `y` runs in the request's cells: `image` (row 0 at the top, the default) or
        `grid` (ROS OccupancyGrid rows, row 0 at the bottom).
      enum:
      - image
      - grid
    ErrorBody:
      type: object
      required:
      - error
      - error_type
      properties:
        error:
          type: string
          description: What went wrong and what to send instead.
        error_type:
          type: string
          description: |-
            Machine-readable kind: malformed, too_large, unsupported_media_type, validation,
            unauthorized, not_found, overloaded, unavailable, timeout, internal.
    ExploreRequest:
      type: object
      required:
      - map
      - robots
      - algorithm
      properties:
        algorithm:
          type: string
          description: lawnmower | kmeans_u | kmeans_r | kmeans_u2
          example: kmeans_u2
        coords:
          $ref: '#/components/schemas/Coords'
        distance:
          type:
          - string
          - 'null'
          description: euclidean (default) or path_length.
        footprint:
          type:
          - integer
          - 'null'
          description: Sensor footprint side in pixels (default 48 = 3x3 patches).
          minimum: 0
        map:
          $ref: '#/components/schemas/MapRequest'
          description: The team's merged knowledge; unknown pixels are unexplored.
        phase:
          type:
          - string
          - 'null'
          description: The `phase` of the previous step's answer (explore | return).
        predict:
          type:
          - boolean
          - 'null'
          description: Predict the whole map and return it (default true; KMeans-U2 predicts regardless).
        prev_centres:
          type: array
          items:
            type: object
          description: The `centres` of the previous step's answer (empty on the first step).
        robots:
          type: array
          items:
            $ref: '#/components/schemas/CellXY'
        seed:
          type:
          - integer
          - 'null'
          format: int64
          description: k-means seed (default 0).
          minimum: 0
        stable_tol:
          type:
          - number
          - 'null'
          format: double
          description: Largest centre move in pixels that still counts as stable (default 1).
        uncertainty:
          oneOf:
          - $ref: '#/components/schemas/UncertaintyOptions'
          - type: 'null'
        variance_quantile:
          type:
          - number
          - 'null'
          format: float
          description: 'KMeans-U2 default threshold rule, in (0, 1): default 0.9 (the top 10 % most uncertain).'
        variance_threshold:
          type:
          - number
          - 'null'
          format: float
          description: |-
            KMeans-U2: explored cells whose variance exceeds this join the clustering. Default: the
            `variance_quantile` of the map's variance.
      additionalProperties: false
    ExploreResponse:
      type: object
      required:
      - targets
      - centres
      - assignment
      - stabilised
      - done
      - phase
      - candidates
      - explored_fraction
      - timings_ms
      properties:
        assignment:
          type: array
          items:
            type:
            - integer
            - 'null'
            minimum: 0
        candidates:
          type: integer
          minimum: 0
        centre_shift:
          type:
          - number
          - 'null'
          format: double
        centres:
          type: array
          items:
            type: object
        done:
          type: boolean
        explored_fraction:
          type: number
          format: double
          description: Fraction of pixels observed.
        phase:
          type: string
        prediction_png:
          type:
          - string
          - 'null'
          description: Composite of observed and predicted classes (PNG base64), when predicted.
        stabilised:
          type: boolean
        targets:
          type: array
          items:
            $ref: '#/components/schemas/CellXY'
          description: One target per robot, in the robots' order.
        timings_ms:
          $ref: '#/components/schemas/TimingsMs'
        variance_threshold:
          type:
          - number
          - 'null'
          format: float
    GridAnswer:
      type: object
      description: The predicted map in the caller's own format when it came as a grid.
      properties:
        map_server:
          oneOf:
          - $ref: '#/components/schemas/MapServerPayload'
            description: 'For map_server input: the YAML and the PGM (254 free / 0 occupied / 205 unknown), base64.'
          - type: 'null'
        occupancy_grid:
          type:
          - object
          - 'null'
          description: Same header and info (georeferencing unchanged); observed cells bit-identical.
    Info:
      type: object
      required:
      - service
      - version
      - model
      - limits
      - api_key_required
      - uptime_s
      - queued
      - ready
      properties:
        api_key_required:
          type: boolean
        limits:
          $ref: '#/components/schemas/Limits'
        model:
          $ref: '#/components/schemas/ModelInfo'
        queued:
          type: integer
          description: Current queue length.
          minimum: 0
        ready:
          type: boolean
        service:
          type: string
        uptime_s:
          type: number
          format: double
        version:
          type: string
    InpaintResponse:
      type: object
      required:
      - model
      - modality
      - width
      - height
      - composite_png
      - prediction_png
      - mask
      - timings_ms
      properties:
        composite_png:
          type: string
          description: The prediction with every known pixel pasted back, PNG base64.
        grid:
          oneOf:
          - $ref: '#/components/schemas/GridAnswer'
            description: 'For grid input: the same grid with unknown cells predicted.'
          - type: 'null'
        height:
          type: integer
          minimum: 0
        labels_png:
          type:
          - string
          - 'null'
          description: 'Labelled modalities: the composite snapped to the palette, PNG base64.'
        mask:
          $ref: '#/components/schemas/MaskReport'
        modality:
          type: string
        model:
          type: string
        palette:
          type:
          - array
          - 'null'
          items:
            type: string
          description: The palette labels refer to, `#rrggbb`.
        prediction_png:
          type: string
          description: The model's raw output for every pixel, PNG base64.
        timings_ms:
          $ref: '#/components/schemas/TimingsMs'
        width:
          type: integer
          minimum: 0
    Limits:
      type: object
      required:
      - workers
      - max_batch
      - max_concurrent
      - queue_depth
      - payload_limit
      - max_pixels
      - request_timeout_ms
      - max_uncertainty_samples
      - max_uncertainty_sigma
      - max_robots
      properties:
        max_batch:
          type: integer
          minimum: 0
        max_concurrent:
          type: integer
          minimum: 0
        max_pixels:
          type: integer
          format: int64
          minimum: 0
        max_robots:
          type: integer
          minimum: 0
        max_uncertainty_samples:
          type: integer
          minimum: 0
        max_uncertainty_sigma:
          type: number
          format: float
        payload_limit:
          type: integer
          minimum: 0
        queue_depth:
          type: integer
          minimum: 0
        request_timeout_ms:
          type: integer
          format: int64
          minimum: 0
        workers:
          type: integer
          minimum: 0
    MapRequest:
      type: object
      description: The map and how to read it. Exactly one of `image`, `occupancy_grid`, `map_server`.
      properties:
        image:
          type:
          - string
          - 'null'
          description: Base64 PNG or PGM (a `data:` URL is fine). Fully transparent pixels are unknown.
        map_server:
          oneOf:
          - $ref: '#/components/schemas/MapServerPayload'
          - type: 'null'
        mask:
          type:
          - object
          - 'null'
          description: 'Which patches the model sees; default `{"mode": "unknown_cells"}`.'
        modality:
          type:
          - string
          - 'null'
          description: 'How to read `image`: rgb, semantic, binary or occupancy (3-class colours, the default).'
          example: occupancy
        n:
          type:
          - integer
          - 'null'
          description: 'Uncertainty only: samples (2..=32, default 8).'
          minimum: 0
        occupancy_grid:
          type:
          - object
          - 'null'
          description: A `nav_msgs/OccupancyGrid` as JSON (-1 unknown, 0..100; grid row 0 at the bottom).
        palette:
          type:
          - array
          - 'null'
          items:
            type: string
          description: 'Semantic label colours as `#rrggbb`; default: the distinct visible colours.'
        seed:
          type:
          - integer
          - 'null'
          format: int64
          description: 'Uncertainty only: noise seed (default 0); same request + seed = same answer.'
          minimum: 0
        sigma:
          type:
          - number
          - 'null'
          format: float
          description: 'Uncertainty only: noise standard deviation in unit pixel range (default 0.05, max 0.5).'
        threshold:
          type:
          - number
          - 'null'
          format: float
          description: Known-pixel fraction a patch needs to be visible, in (0, 1]; default 1.
        thresholds:
          type:
          - object
          - 'null'
          description: Occupancy thresholds for grids (percent; ROS map_server trinary defaults).
        variance_as_array:
          type: boolean
          description: 'Uncertainty only: also return the variance as a JSON array (it is always in `variance_f32`).'
      additionalProperties: false
    MapServerPayload:
      type: object
      description: 'A map_server pair: the YAML text and the image file (PGM or PNG), base64.'
      required:
      - yaml
      - image
      properties:
        image:
          type: string
          description: Base64 of the PGM/PNG the YAML's `image` names.
        yaml:
          type: string
    MaskReport:
      type: object
      description: 'What the service did with the map: the effective patch mask of each frame and the framing.'
      required:
      - frames
      - framing
      - known_pixels
      properties:
        frames:
          type: array
          items:
            type: object
        framing:
          type: object
          description: How the map was placed into 224x224 frames (letterbox or tiles).
        known_pixels:
          type: integer
          description: Pixels the caller observed (pasted back bit-identically).
          minimum: 0
    ModelInfo:
      type: object
      description: Facts about the served model, for `/info` and the responses.
      required:
      - id
      - source
      - sha256
      - learned
      - licence
      - untrained
      properties:
        config:
          type:
          - object
          - 'null'
        id:
          type: string
        label_bias:
          type: array
          items:
            type: number
            format: float
          description: |-
            Offsets of the colour-to-class rule (free, occupied, outside) fitted for this model
            (`labels.json`, see `mapmae::labels`); all zero is nearest-colour labelling. Every
            class map the service returns is labelled with it (read from the predictor; this copy
            is what `/info` reports).
        learned:
          type: boolean
        licence:
          type: string
          description: Licence of the weights being served.
        parameters:
          type:
          - integer
          - 'null'
          minimum: 0
        sha256:
          type: string
          description: sha256 of model.safetensors (empty for baselines).
        source:
          type: string
          description: Where it was loaded from.
        untrained:
          type: boolean
          description: 'True for random (untrained) weights: predictions are noise.'
    NavigateRequest:
      type: object
      required:
      - map
      - robot
      - goal
      properties:
        coords:
          $ref: '#/components/schemas/Coords'
        costmap:
          type:
          - object
          - 'null'
          description: Inflation and cost shape (pixels); `unknown` inside it is ignored in favour of `unknown_policy`.
        goal:
          $ref: '#/components/schemas/CellXY'
        include_costmap:
          type: boolean
          description: Return the Nav2 costmap (0..252 free/inflated, 253 inscribed, 254 lethal, 255 unknown) as a grey PNG, base64.
        include_prediction:
          type: boolean
          description: Return the predicted map (class colours, PNG base64).
        map:
          $ref: '#/components/schemas/MapRequest'
          description: |-
            The robot's current knowledge: unknown pixels (transparent, or unknown grid cells) are
            what it has not observed.
        max_step:
          type:
          - integer
          - 'null'
          description: Most moves in this step (default 16).
          minimum: 0
        prediction:
          type:
          - boolean
          - 'null'
          description: Use the model's prediction of unobserved cells (default true).
        robot:
          $ref: '#/components/schemas/CellXY'
        uncertainty:
          oneOf:
          - $ref: '#/components/schemas/UncertaintyOptions'
          - type: 'null'
        unknown_policy:
          type:
          - object
          - 'null'
          description: |-
            How unobserved cells are costed; default `{"kind": "predicted"}` with prediction,
            `{"kind": "free"}` without. `predicted_with_penalty` also computes the uncertainty.
      additionalProperties: false
    NavigateResponse:
      type: object
      required:
      - path
      - path_length
      - path_cost
      - waypoint
      - waypoint_index
      - limit
      - reached
      - prediction_used
      - unknown_policy
      - timings_ms
      properties:
        costmap_png:
          type:
          - string
          - 'null'
        limit:
          type: string
          description: 'Why the waypoint is there: goal, max_step or frontier.'
        path:
          type: array
          items:
            $ref: '#/components/schemas/CellXY'
        path_cost:
          type: number
          format: double
        path_length:
          type: number
          format: double
        prediction_png:
          type:
          - string
          - 'null'
        prediction_used:
          type: boolean
        reached:
          type: boolean
        timings_ms:
          $ref: '#/components/schemas/TimingsMs'
        unknown_policy:
          type: object
        waypoint:
          $ref: '#/components/schemas/CellXY'
          description: 'Where to move in this step: `path[..=waypoint_index]`.'
        waypoint_index:
          type: integer
          minimum: 0
    Status:
      type: object
      required:
      - status
      properties:
        status:
          type: string
    TimingsMs:
      type: object
      required:
      - queue
      - inference
      properties:
        inference:
          type: number
          format: double
        queue:
          type: number
          format: double
    UncertaintyOptions:
      type: object
      description: The noise-perturbation settings used when a step needs uncertainty.
      properties:
        n:
          type:
          - integer
          - 'null'
          minimum: 0
        seed:
          type:
          - integer
          - 'null'
          format: int64
          minimum: 0
        sigma:
          type:
          - number
          - 'null'
          format: float
      additionalProperties: false
    UncertaintyResponse:
      type: object
      required:
      - model
      - width
      - height
      - n
      - sigma
      - seed
      - variance_f32
      - heatmap_png
      - variance_max
      - variance_mean
      - mean_png
      - mask
      - timings_ms
      properties:
        heatmap_png:
          type: string
          description: Viewable heatmap of the variance (min-max scaled), PNG base64.
        height:
          type: integer
          minimum: 0
        mask:
          $ref: '#/components/schemas/MaskReport'
        mean_png:
          type: string
          description: Mean of the n predictions with known pixels pasted back, PNG base64.
        model:
          type: string
        n:
          type: integer
          minimum: 0
        seed:
          type: integer
          format: int64
          minimum: 0
        sigma:
          type: number
          format: float
        timings_ms:
          $ref: '#/components/schemas/TimingsMs'
        variance:
          type:
          - array
          - 'null'
          items:
            type: number
            format: float
          description: The same values as a JSON array, when `variance_as_array` was set.
        variance_f32:
          type: string
          description: Per-pixel variance summed over channels (unit range), little-endian f32, row-major, base64.
        variance_max:
          type: number
          format: float
        variance_mean:
          type: number
          format: float
        width:
          type: integer
          minimum: 0
tags:
- name: predict
  description: Inpainting and uncertainty
- name: plan
  description: Navigation and exploration steps
- name: probe
  description: Health, info and metrics
