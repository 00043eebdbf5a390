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
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: warming up or shutting down
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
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
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Info'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /live:
    get:
      tags:
      - probe
      summary: 'Liveness: 200 while the process serves HTTP.'
      operationId: live
      responses:
        '200':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Status'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /metrics:
    get:
      tags:
      - probe
      summary: Prometheus text exposition.
      operationId: metrics
      responses:
        '200':
          description: Prometheus text format
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            text/plain: {}
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/inpaint:
    post:
      tags:
      - predict
      summary: Predict the unknown part of a map.
      operationId: inpaint
      parameters:
      - name: modality
        in: query
        description: How to read the image (default occupancy).
        required: false
        schema:
          type: string
          enum:
          - rgb
          - semantic
          - binary
          - occupancy
      - name: mask
        in: query
        description: 'A mask in query form: `fov_rings:2`, `visible:1,2,3`, `masked:0,13`, `grid:<14 rows split by />`, `unknown_cells`.'
        required: false
        schema:
          type: string
          pattern: ^(unknown_cells|unknown|(fov_rings|fov):[1-3]|(visible|masked):((1[0-8][0-9]|19[0-5]|[1-9]?[0-9])(,(1[0-8][0-9]|19[0-5]|[1-9]?[0-9]))*)?|grid:([01#.]{14}/){13}[01#.]{14})$
      - name: fov_rings
        in: query
        description: Shortcut for `mask=fov_rings:N`, used when `mask` is absent.
        required: false
        schema:
          type: integer
          maximum: 3
          minimum: 1
      - name: threshold
        in: query
        description: Known-pixel fraction for a patch to be visible, (0, 1].
        required: false
        schema:
          type: number
          format: double
          maximum: 1
          exclusiveMinimum: 0
      - name: palette
        in: query
        description: Comma-separated `#rrggbb` semantic palette (the `#` may be left out).
        required: false
        schema:
          type: string
          pattern: ^#?[0-9a-fA-F]{6}(,#?[0-9a-fA-F]{6})*$
      - name: output
        in: query
        description: What a bare-image answer contains (default composite).
        required: false
        schema:
          type: string
          description: What a bare-image `/v1/inpaint` answers with.
          enum:
          - composite
          - prediction
          - labels
          - probabilities
      - name: probabilities
        in: query
        description: |-
          JSON answers: also send `probabilities_png` (class-probability models only; 422
          otherwise).
        required: false
        schema:
          type: boolean
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MapRequest'
          image/png:
            schema:
              $ref: '#/components/schemas/ImageBytes'
          image/x-portable-graymap:
            schema:
              $ref: '#/components/schemas/ImageBytes'
        required: true
      responses:
        '200':
          description: prediction (JSON, or image/png for a bare-image request)
          headers:
            x-inference-time:
              schema:
                type: string
            x-queue-time:
              schema:
                type: string
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
            x-total-time:
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/InpaintResponse'
            image/png:
              schema:
                $ref: '#/components/schemas/ImageBytes'
        '400':
          description: malformed body or image
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          description: missing or wrong API key
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: the body did not arrive within --body-read-timeout-ms
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          description: body over the payload limit
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          description: unsupported content type
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: invalid mask, palette, parameters or map size
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          description: overloaded; see Retry-After
          headers:
            retry-after:
              schema:
                type: integer
                format: int64
                minimum: 0
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '500':
          description: internal error
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          description: not ready or shutting down
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          description: request timed out
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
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
        description: a nav_msgs/OccupancyGrid JSON, or a request object
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/OccupancyBody'
        required: true
      responses:
        '200':
          description: the grid with unknown cells predicted (same header and info)
          headers:
            x-inference-time:
              schema:
                type: string
            x-queue-time:
              schema:
                type: string
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
            x-total-time:
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/OccupancyAnswer'
        '400':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: the body did not arrive within --body-read-timeout-ms
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          headers:
            retry-after:
              schema:
                type: integer
                format: int64
                minimum: 0
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '500':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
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
          headers:
            x-inference-time:
              schema:
                type: string
            x-queue-time:
              schema:
                type: string
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
            x-total-time:
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExploreResponse'
        '400':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: the body did not arrive within --body-read-timeout-ms
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: robot in a wall, footprint larger than the map, bad parameters
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          headers:
            retry-after:
              schema:
                type: integer
                format: int64
                minimum: 0
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '500':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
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
          headers:
            x-inference-time:
              schema:
                type: string
            x-queue-time:
              schema:
                type: string
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
            x-total-time:
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/NavigateResponse'
        '400':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: the body did not arrive within --body-read-timeout-ms
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          description: robot in a wall, goal outside the map, bad parameters (`validation`); no route (`no_path`)
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          headers:
            retry-after:
              schema:
                type: integer
                format: int64
                minimum: 0
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '500':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
  /v1/uncertainty:
    post:
      tags:
      - predict
      summary: |-
        Per-pixel uncertainty: variance of n predictions on noise-perturbed inputs (the default), or
        from one forward the entropy or 1 - max of the class probabilities (`method`).
      operationId: uncertainty
      parameters:
      - name: modality
        in: query
        description: How to read the image (default occupancy).
        required: false
        schema:
          type: string
          enum:
          - rgb
          - semantic
          - binary
          - occupancy
      - name: mask
        in: query
        description: 'A mask in query form: `fov_rings:2`, `visible:1,2,3`, `masked:0,13`, `grid:<14 rows split by />`, `unknown_cells`.'
        required: false
        schema:
          type: string
          pattern: ^(unknown_cells|unknown|(fov_rings|fov):[1-3]|(visible|masked):((1[0-8][0-9]|19[0-5]|[1-9]?[0-9])(,(1[0-8][0-9]|19[0-5]|[1-9]?[0-9]))*)?|grid:([01#.]{14}/){13}[01#.]{14})$
      - name: fov_rings
        in: query
        description: Shortcut for `mask=fov_rings:N`, used when `mask` is absent.
        required: false
        schema:
          type: integer
          maximum: 3
          minimum: 1
      - name: threshold
        in: query
        description: Known-pixel fraction for a patch to be visible, (0, 1].
        required: false
        schema:
          type: number
          format: double
          maximum: 1
          exclusiveMinimum: 0
      - name: palette
        in: query
        description: Comma-separated `#rrggbb` semantic palette (the `#` may be left out).
        required: false
        schema:
          type: string
          pattern: ^#?[0-9a-fA-F]{6}(,#?[0-9a-fA-F]{6})*$
      - name: output
        in: query
        description: What a bare-image answer contains (default heatmap).
        required: false
        schema:
          type: string
          description: What a bare-image `/v1/uncertainty` answers with.
          enum:
          - heatmap
          - mean
      - name: method
        in: query
        description: |-
          How uncertainty is computed (JSON bodies too; default `noise_variance`, the paper's).
          `entropy` and `one_minus_max` take one forward and need a model that outputs class
          probabilities (`mapmae_output: class_logits` in its config.json); 422 otherwise.
        required: false
        schema:
          type: string
          description: How per-pixel uncertainty is computed.
          enum:
          - noise_variance
          - entropy
          - one_minus_max
      - name: n
        in: query
        description: Samples of `noise_variance` (default 8).
        required: false
        schema:
          type: integer
          maximum: 32
          minimum: 2
      - name: sigma
        in: query
        description: Noise of `noise_variance`, unit pixel range (default 0.05).
        required: false
        schema:
          type: number
          format: double
          maximum: 0.5
          exclusiveMinimum: 0
      - name: seed
        in: query
        required: false
        schema:
          type: integer
          format: int64
          maximum: 18446744073709551615
          minimum: 0
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MapRequest'
          image/png:
            schema:
              $ref: '#/components/schemas/ImageBytes'
          image/x-portable-graymap:
            schema:
              $ref: '#/components/schemas/ImageBytes'
        required: true
      responses:
        '200':
          description: variance map (JSON, or a PNG for a bare-image request)
          headers:
            x-inference-time:
              schema:
                type: string
            x-queue-time:
              schema:
                type: string
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
            x-total-time:
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/UncertaintyResponse'
            image/png:
              schema:
                $ref: '#/components/schemas/ImageBytes'
        '400':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '401':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '408':
          description: the body did not arrive within --body-read-timeout-ms
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '413':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '415':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '422':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '429':
          headers:
            retry-after:
              schema:
                type: integer
                format: int64
                minimum: 0
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '431':
          description: request line and headers over --max-header-bytes
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '500':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '503':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
        '504':
          headers:
            x-request-id:
              schema:
                type: string
              description: 'the request''s id: the caller''s `x-request-id` if it sent one, else a generated UUID; every log line of the request carries it'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ErrorBody'
components:
  schemas:
    Convention:
      type: string
      description: How cell values encode occupancy.
      enum:
      - auto
      - percent
      - binary
    Coords:
      type: string
      description: |-
        Which way `y` runs in the request's cells and centres, in and out: `image` (row 0 at the
        top, the default) or `grid` (ROS OccupancyGrid rows, row 0 at the bottom).
      enum:
      - image
      - grid
    EffectiveMask:
      type: object
      description: The mask actually applied to one 224x224 frame, as the response states it.
      required:
      - visible
      - mask_ratio
      - grid_string
      properties:
        grid_string:
          type: string
          description: '`visible` as a 14x14 grid string (see [`grid_string`]).'
        mask_ratio:
          type: number
          format: float
          description: Fraction of patches hidden from the model.
        visible:
          type: array
          items:
            type: integer
            minimum: 0
          description: Visible patch indices, ascending.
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
          $ref: '#/components/schemas/ErrorKind'
          description: Machine-readable kind; clients branch on this, never on `error`.
    ErrorKind:
      type: string
      description: |-
        What kind of failure an error answer reports; one kind per way a client must react (fix the
        request, stop planning this route, back off and retry, wait for readiness, ...).
      enum:
      - bad_request
      - payload_too_large
      - unsupported_media_type
      - validation
      - no_path
      - unauthorized
      - not_found
      - method_not_allowed
      - overloaded
      - not_ready
      - timeout
      - internal
    ExploreAlgorithm:
      type: string
      enum:
      - lawnmower
      - kmeans_u
      - kmeans_r
      - kmeans_u2
    ExplorePhase:
      type: string
      enum:
      - explore
      - return
    ExploreRequest:
      type: object
      required:
      - map
      - robots
      - algorithm
      properties:
        algorithm:
          $ref: '#/components/schemas/ExploreAlgorithm'
        coords:
          $ref: '#/components/schemas/Coords'
        distance:
          oneOf:
          - type: string
            enum:
            - euclidean
            - path_length
          - type: 'null'
        footprint:
          type:
          - integer
          - 'null'
          description: |-
            Sensor footprint side in pixels, at most the map's shorter side (default 48 = 3x3 patches,
            or that side on a smaller map).
          minimum: 1
        map:
          allOf:
          - $ref: '#/components/schemas/MapRequest'
          - type: object
            properties:
              modality:
                oneOf:
                - type: string
                  enum:
                  - occupancy
                  - binary
                - type: 'null'
        motion:
          oneOf:
          - type: string
            description: How the robots move, driving through free space or flying over obstacles.
            enum:
            - ground
            - aerial
          - type: 'null'
          description: |-
            How the robots move (default `ground`); `aerial` robots fly over obstacles, so every cell
            is reachable, robots may stand over walls and distances are straight lines.
        phase:
          $ref: '#/components/schemas/ExplorePhase'
          description: The `phase` of the previous step's answer.
        predict:
          type:
          - boolean
          - 'null'
          description: Predict the whole map and return it (default true; KMeans-U2 predicts regardless).
        prev_centres:
          type: array
          items:
            type: object
            required:
            - x
            - y
            properties:
              x:
                type: number
              y:
                type: number
          maxItems: 64
        robots:
          type: array
          items:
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
          maxItems: 64
          minItems: 1
        seed:
          type:
          - integer
          - 'null'
          format: int64
          description: k-means seed (default 0).
          maximum: 18446744073709551615
          minimum: 0
        stable_tol:
          type:
          - number
          - 'null'
          format: double
          description: Largest centre move in pixels that still counts as stable (default 1).
          minimum: 0
        u2_rule:
          oneOf:
          - type: string
            description: KMeans-U2's reading of the paper's rule on which cells to cluster.
            enum:
            - weighted
            - non_zero
            - quantile
          - type: 'null'
          description: |-
            KMeans-U2's reading of the paper's rule (default `weighted`: unexplored cells only,
            weighted by their variance, so a run ends once everything is seen; `non_zero` and
            `quantile` also cluster explored free cells above `variance_threshold`, default 0 and the
            `variance_quantile` respectively).
        uncertainty:
          oneOf:
          - $ref: '#/components/schemas/UncertaintyOptions'
          - type: 'null'
        variance_quantile:
          type:
          - number
          - 'null'
          format: double
          description: 'KMeans-U2 default threshold rule (default 0.9: the top 10 % most uncertain).'
          exclusiveMaximum: 1
          exclusiveMinimum: 0
        variance_threshold:
          type:
          - number
          - 'null'
          format: double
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
            required:
            - x
            - y
            properties:
              x:
                type: number
              y:
                type: number
        done:
          type: boolean
        explored_fraction:
          type: number
          format: double
          description: Fraction of pixels observed.
        phase:
          $ref: '#/components/schemas/ExplorePhase'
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
        timings_ms:
          $ref: '#/components/schemas/TimingsMs'
        variance_threshold:
          type:
          - number
          - 'null'
          format: float
          description: 'KMeans-U2: the variance threshold the step used.'
    Framing:
      type: object
      description: 'How a map was framed: serialisable so a response can state it, and all `unframe` needs.'
      required:
      - mode
      - map_width
      - map_height
      - tile_size
      - overlap
      - xs
      - ys
      - tiles
      properties:
        map_height:
          type: integer
          minimum: 0
        map_width:
          type: integer
          minimum: 0
        mode:
          $ref: '#/components/schemas/FramingMode'
        overlap:
          type: integer
          minimum: 0
        tile_size:
          type: integer
          minimum: 0
        tiles:
          type: array
          items:
            $ref: '#/components/schemas/TileRect'
          description: Every tile's corner, index = row * xs.len() + col.
        xs:
          type: array
          items:
            type: integer
            minimum: 0
          description: Tile x offsets (columns) and y offsets (rows); tiles are row-major over these.
        ys:
          type: array
          items:
            type: integer
            minimum: 0
    FramingMode:
      type: string
      enum:
      - letterbox
      - tiles
    GridAnswer:
      type: object
      description: The predicted map in the caller's own format when it came as a grid.
      required:
      - occupancy_grid
      - map_server
      properties:
        map_server:
          oneOf:
          - $ref: '#/components/schemas/MapServerPayload'
            description: 'For map_server input: the YAML and the PGM (254 free / 0 occupied / 205 unknown), base64.'
          - type: 'null'
        occupancy_grid:
          oneOf:
          - $ref: '#/components/schemas/OccupancyGrid'
            description: Same header and info (georeferencing unchanged); observed cells bit-identical.
          - type: 'null'
    GridHeader:
      type: object
      description: |-
        `std_msgs/Header`. `stamp` is kept as opaque JSON because ROS 1 (`secs`, `nsecs`) and ROS 2
        (`sec`, `nanosec`) spell it differently and we only echo it; other fields (ROS 1 `seq`) ride
        along in `extra` so the header comes back exactly as sent.
      properties:
        frame_id:
          type: string
        stamp:
          type:
          - object
          - 'null'
    GridPoint:
      type: object
      required:
      - x
      - y
      properties:
        x:
          type: number
          format: double
        y:
          type: number
          format: double
        z:
          type: number
          format: double
    ImageBytes:
      type: string
      format: map-image-bytes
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
          $ref: '#/components/schemas/Modality'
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
          description: |-
            The model's raw output for every pixel, PNG base64; for class-probability models the
            colour of each pixel's most likely class.
        probabilities_png:
          type:
          - string
          - 'null'
          description: |-
            With `probabilities=true` (class-probability models): every pixel's probabilities of
            occupied, free and outside as its red, green and blue channel, round(255 p), PNG
            base64. At observed pixels they are the model's own reconstruction.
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
    MapMetaData:
      type: object
      description: '`nav_msgs/MapMetaData`. Numbers are `f64` so whatever the caller wrote comes back verbatim.'
      required:
      - resolution
      - width
      - height
      properties:
        height:
          type: integer
          format: int32
          minimum: 1
        map_load_time:
          type:
          - object
          - 'null'
        origin:
          $ref: '#/components/schemas/Pose'
        resolution:
          type: number
          format: double
          description: Metres per cell.
          exclusiveMinimum: 0
        width:
          type: integer
          format: int32
          minimum: 1
    MapRequest:
      allOf:
      - type: object
        description: The map and how to read it. Exactly one of `image`, `occupancy_grid`, `map_server`.
        properties:
          image:
            type:
            - string
            - 'null'
            format: map-image
            description: Base64 PNG or PGM (a `data:` URL is fine). Fully transparent pixels are unknown.
          map_server:
            oneOf:
            - $ref: '#/components/schemas/MapServerPayload'
            - type: 'null'
          mask:
            oneOf:
            - $ref: '#/components/schemas/MaskSpec'
              description: 'Which patches the model sees; default `{"mode": "unknown_cells"}`.'
            - type: 'null'
          modality:
            oneOf:
            - $ref: '#/components/schemas/Modality'
              description: 'How to read `image` (default occupancy: the 3-class colours).'
            - type: 'null'
          n:
            type:
            - integer
            - 'null'
            description: 'Uncertainty only: samples (default 8).'
            maximum: 32
            minimum: 2
          occupancy_grid:
            oneOf:
            - $ref: '#/components/schemas/OccupancyGrid'
              description: A `nav_msgs/OccupancyGrid` as JSON (-1 unknown, 0..100; grid row 0 at the bottom).
            - type: 'null'
          palette:
            oneOf:
            - type: array
              items:
                type: string
                pattern: ^#?[0-9a-fA-F]{6}$
              maxItems: 256
              minItems: 1
              uniqueItems: true
            - type: 'null'
          seed:
            type:
            - integer
            - 'null'
            format: int64
            description: 'Uncertainty only: noise seed (default 0); same request + seed = same answer.'
            maximum: 18446744073709551615
            minimum: 0
          sigma:
            type:
            - number
            - 'null'
            format: double
            description: 'Uncertainty only: noise standard deviation in unit pixel range (default 0.05).'
            maximum: 0.5
            exclusiveMinimum: 0
          threshold:
            type:
            - number
            - 'null'
            format: double
            description: Known-pixel fraction a patch needs to be visible, in (0, 1]; default 1.
            maximum: 1
            exclusiveMinimum: 0
          thresholds:
            oneOf:
            - $ref: '#/components/schemas/Thresholds'
              description: Occupancy thresholds for grids (fractions; ROS map_server trinary defaults).
            - type: 'null'
          uncertainty_grid:
            type: boolean
            description: |-
              Uncertainty only, for an `occupancy_grid` or `map_server` map (422 for an image): also
              return the uncertainty as that map's `nav_msgs/OccupancyGrid`, the answer's
              `occupancy_grid`, which a ROS stack publishes beside the prediction as it is.
          variance_as_array:
            type: boolean
            description: 'Uncertainty only: also return the variance as a JSON array (it is always in `variance_f32`).'
        additionalProperties: false
      - oneOf:
        - type: object
          required:
          - image
          properties:
            image:
              type: string
        - type: object
          required:
          - occupancy_grid
          properties:
            occupancy_grid:
              type: object
        - type: object
          required:
          - map_server
          properties:
            map_server:
              type: object
    MapServerPayload:
      type: object
      description: 'A map_server pair: the YAML text and the image file (PGM or PNG), base64.'
      required:
      - yaml
      - image
      properties:
        image:
          type: string
          format: map-image
          description: Base64 of the PGM/PNG the YAML's `image` names.
        yaml:
          type: string
          format: map-server-yaml
      additionalProperties: false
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
            $ref: '#/components/schemas/EffectiveMask'
        framing:
          $ref: '#/components/schemas/Framing'
          description: How the map was placed into 224x224 frames (letterbox or tiles).
        known_pixels:
          type: integer
          description: Pixels the caller observed (pasted back bit-identically).
          minimum: 0
    MaskSpec:
      oneOf:
      - type: object
        description: These patches are visible (where their pixels are known); all others are hidden.
        required:
        - patches
        - mode
        properties:
          mode:
            type: string
            enum:
            - visible
          patches:
            type: array
            items:
              type: integer
              maximum: 195
              minimum: 0
            uniqueItems: true
      - type: object
        description: These patches are hidden; all others are visible where known.
        required:
        - patches
        - mode
        properties:
          mode:
            type: string
            enum:
            - masked
          patches:
            type: array
            items:
              type: integer
              maximum: 195
              minimum: 0
            uniqueItems: true
      - type: object
        description: 14 rows of 14 characters, '1'/'#' visible, '0'/'.' hidden, rows split by newline or '/'.
        required:
        - grid
        - mode
        properties:
          grid:
            type: string
            pattern: ^([ \t\r]*[\n/])*[ \t\r]*[01#.]{14}[ \t\r]*(([\n/][ \t\r]*)+[01#.]{14}[ \t\r]*){13}([\n/][ \t\r]*)*$
          mode:
            type: string
            enum:
            - grid
      - type: object
        description: 'The paper''s field-of-view expansion: the outer 1..=3 rings of patches hidden.'
        required:
        - rings
        - mode
        properties:
          mode:
            type: string
            enum:
            - fov_rings
          rings:
            type: integer
            maximum: 3
            minimum: 1
      - type: object
        description: A PNG of the map's size, white (and opaque) = known, base64.
        required:
        - png
        - mode
        properties:
          mode:
            type: string
            enum:
            - pixel_mask
          png:
            type: string
            format: map-image
      - type: object
        description: Predict exactly what the input does not know (unknown occupancy cells, transparent pixels).
        required:
        - mode
        properties:
          mode:
            type: string
            enum:
            - unknown_cells
      description: |-
        A caller's mask request. JSON: `{"mode": "visible", "patches": [..]}`, `{"mode": "masked",
        "patches": [..]}`, `{"mode": "grid", "grid": "1110.../..."}`, `{"mode": "fov_rings", "rings": 2}`,
        `{"mode": "pixel_mask", "png": "<base64>"}`, `{"mode": "unknown_cells"}`. Query strings: see
        [`MaskSpec::from_str`]. Patch-level variants address the 14x14 grid of one 224x224 frame.
    Modality:
      type: string
      enum:
      - rgb
      - semantic
      - binary
      - occupancy
    ModelInfo:
      type: object
      description: |-
        Facts about the served model, for `/info` and the responses. It names the model (its
        directory's name, or the baseline's), never where it was loaded from: a caller needs to know
        which weights answer and under which licence, not the layout of the host that serves them.
      required:
      - id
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
          description: The model directory's name (`mapmae-small`), or the baseline's (`nearest`).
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
          oneOf:
          - type: object
            properties:
              cost_scaling:
                type: number
                maximum: 3.4028234663852886e38
                minimum: 0
              inflation_radius:
                type: number
                maximum: 32
                minimum: 0
              inflation_weight:
                type: number
                maximum: 1000
                minimum: 0
              inscribed_radius:
                type: number
                maximum: 32
                minimum: 0
              unknown:
                oneOf:
                - type: object
                  required:
                  - kind
                  properties:
                    kind:
                      type: string
                      enum:
                      - free
                      - lethal
                      - predicted
                - type: object
                  required:
                  - kind
                  - threshold
                  - penalty
                  properties:
                    kind:
                      type: string
                      enum:
                      - predicted_with_penalty
                    penalty:
                      type: number
                      maximum: 1000
                      minimum: 0
                    threshold:
                      type: number
                      maximum: 3.4028234663852886e38
                      minimum: -3.4028234663852886e38
          - type: 'null'
        goal:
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
        horizon:
          oneOf:
          - oneOf:
            - type: object
              required:
              - fov_rings
              properties:
                fov_rings:
                  type: integer
                  maximum: 3
                  minimum: 1
              additionalProperties: false
            - type: string
              enum:
              - all
          - type: 'null'
        include_costmap:
          type: boolean
          description: Return the Nav2 costmap (0..252 free/inflated, 253 inscribed, 254 lethal, 255 unknown) as a grey PNG, base64.
        include_prediction:
          type: boolean
          description: Return the predicted map (class colours, PNG base64).
        map:
          allOf:
          - $ref: '#/components/schemas/MapRequest'
          - type: object
            properties:
              modality:
                oneOf:
                - type: string
                  enum:
                  - occupancy
                  - binary
                - type: 'null'
        max_step:
          type:
          - integer
          - 'null'
          description: Most moves in this step (default 16).
          minimum: 1
        prediction:
          type:
          - boolean
          - 'null'
          description: Use the model's prediction of unobserved cells (default true).
        robot:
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
        uncertainty:
          oneOf:
          - $ref: '#/components/schemas/UncertaintyOptions'
          - type: 'null'
        unknown_policy:
          oneOf:
          - oneOf:
            - type: object
              required:
              - kind
              properties:
                kind:
                  type: string
                  enum:
                  - free
                  - lethal
                  - predicted
            - type: object
              required:
              - kind
              - threshold
              - penalty
              properties:
                kind:
                  type: string
                  enum:
                  - predicted_with_penalty
                penalty:
                  type: number
                  maximum: 1000
                  minimum: 0
                threshold:
                  type: number
                  maximum: 3.4028234663852886e38
                  minimum: -3.4028234663852886e38
          - type: 'null'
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
          enum:
          - goal
          - max_step
          - frontier
        path:
          type: array
          items:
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
          oneOf:
          - type: object
            required:
            - kind
            properties:
              kind:
                type: string
                enum:
                - free
                - lethal
                - predicted
          - type: object
            required:
            - kind
            - threshold
            - penalty
            properties:
              kind:
                type: string
                enum:
                - predicted_with_penalty
              penalty:
                type: number
                maximum: 1000
                minimum: 0
              threshold:
                type: number
        waypoint:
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
        waypoint_index:
          type: integer
          minimum: 0
    OccupancyAnswer:
      oneOf:
      - $ref: '#/components/schemas/OccupancyGrid'
      - $ref: '#/components/schemas/GridAnswer'
      description: 'The answer of `/v1/occupancy/predict`: a grid for a bare grid, else a [`GridAnswer`].'
    OccupancyBody:
      oneOf:
      - $ref: '#/components/schemas/OccupancyGrid'
      - $ref: '#/components/schemas/OccupancyRequest'
      description: 'The body of `/v1/occupancy/predict`: a bare grid or a request object.'
    OccupancyGrid:
      type: object
      description: '`nav_msgs/OccupancyGrid`: `data[gy * width + gx]`, grid row `gy = 0` at the bottom.'
      required:
      - info
      - data
      properties:
        data:
          type: array
          items:
            type: integer
            maximum: 100
            minimum: -1
        header:
          $ref: '#/components/schemas/GridHeader'
        info:
          $ref: '#/components/schemas/MapMetaData'
    OccupancyRequest:
      allOf:
      - type: object
        description: |-
          `/v1/occupancy/predict` as a request object: a grid (or map_server pair) and how to read it.
          Exactly one of `occupancy_grid`, `map_server`.
        properties:
          map_server:
            oneOf:
            - $ref: '#/components/schemas/MapServerPayload'
              description: The files map_server reads, for maps saved to disk rather than published.
            - type: 'null'
          mask:
            oneOf:
            - $ref: '#/components/schemas/MaskSpec'
              description: 'Which patches the model sees; default: every patch without unknown cells.'
            - type: 'null'
          occupancy_grid:
            oneOf:
            - $ref: '#/components/schemas/OccupancyGrid'
              description: The grid as a robot stack publishes it; its header, resolution and origin come back as sent.
            - type: 'null'
          threshold:
            type:
            - number
            - 'null'
            format: double
            description: |-
              Share of a patch's cells that must be observed for the model to see it, in (0, 1];
              default 1, so a partly observed patch is predicted whole.
            maximum: 1
            exclusiveMinimum: 0
          thresholds:
            oneOf:
            - $ref: '#/components/schemas/Thresholds'
              description: Cell values that read as occupied and free (default map_server's trinary thresholds).
            - type: 'null'
        additionalProperties: false
      - oneOf:
        - type: object
          required:
          - occupancy_grid
          properties:
            occupancy_grid:
              type: object
        - type: object
          required:
          - map_server
          properties:
            map_server:
              type: object
    Pose:
      type: object
      description: '`geometry_msgs/Pose` of cell (0,0)''s corner.'
      required:
      - position
      properties:
        orientation:
          $ref: '#/components/schemas/Quaternion'
        position:
          $ref: '#/components/schemas/GridPoint'
    ProbeStatus:
      type: string
      enum:
      - ready
      - alive
    Quaternion:
      type: object
      properties:
        w:
          type: number
          format: double
        x:
          type: number
          format: double
        y:
          type: number
          format: double
        z:
          type: number
          format: double
    Status:
      type: object
      required:
      - status
      properties:
        status:
          $ref: '#/components/schemas/ProbeStatus'
    Thresholds:
      type: object
      description: |-
        Thresholds on p = value / 100, map_server's trinary rule: occupied if p > `occupied`, free
        if p < `free`, otherwise unknown. With the defaults (0.65, 0.196) that is 66..=100 occupied,
        0..=19 free, 20..=65 unknown (so they are predicted, not trusted).
      properties:
        convention:
          $ref: '#/components/schemas/Convention'
        free:
          type: number
          format: double
          maximum: 1
          minimum: 0
        occupied:
          type: number
          format: double
          maximum: 1
          minimum: 0
    TileRect:
      type: object
      description: Top-left corner of a tile in map pixels (it may extend past the map on an axis of < 224).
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
    TimingsMs:
      type: object
      description: Where a request's time went, in milliseconds.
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
    UncertaintyMethod:
      type: string
      description: How per-pixel uncertainty is computed.
      enum:
      - noise_variance
      - entropy
      - one_minus_max
    UncertaintyOptions:
      type: object
      description: The noise-perturbation settings used when a step needs uncertainty.
      properties:
        n:
          type:
          - integer
          - 'null'
          description: |-
            Noise-perturbed forwards whose variance the step reads (default 8); more samples steady
            the variance at a linear cost in CPU.
          maximum: 32
          minimum: 2
        seed:
          type:
          - integer
          - 'null'
          format: int64
          description: Noise seed (default 0), so a replayed step plans the same.
          maximum: 18446744073709551615
          minimum: 0
        sigma:
          type:
          - number
          - 'null'
          format: double
          description: |-
            Input noise in unit pixel range (default 0.05): large enough to move the prediction
            where it is fragile, small enough not to change what is observed.
          maximum: 0.5
          exclusiveMinimum: 0
      additionalProperties: false
    UncertaintyResponse:
      type: object
      required:
      - model
      - width
      - height
      - method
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
          description: |-
            Mean of the n predictions with known pixels pasted back, PNG base64 (one-forward
            methods: the prediction).
        method:
          $ref: '#/components/schemas/UncertaintyMethod'
          description: How the values were computed; `n` and `sigma` apply to `noise_variance` only.
        model:
          type: string
        n:
          type: integer
          minimum: 0
        occupancy_grid:
          oneOf:
          - $ref: '#/components/schemas/OccupancyGrid'
            description: |-
              With `uncertainty_grid`: the uncertainty as the caller's grid, header and info as sent,
              each cell round(100 * value / the method's largest value) (`entropy` 1, `one_minus_max`
              2/3, `noise_variance` 3/4), so 0..100 on the same scale on every map, and 0 where the
              cell was observed.
          - type: 'null'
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
          description: |-
            Per-pixel uncertainty, little-endian f32, row-major, base64: for `noise_variance` the
            variance summed over channels (unit range), for `entropy` the class entropy over ln 3
            (0 to 1), for `one_minus_max` 1 - the largest class probability (0 to 2/3). 0 at observed
            pixels.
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
