# The gateway on the Bullet twin. Changing the backend is an edit of `backend:` and nothing
# else (mega.yaml comes with the Mega backend). Paths are relative to this file.
listen:
  address: 127.0.0.1     # loopback only; 0.0.0.0 to serve the network
  port: 7447             # 0 = any free port (braccio-gateway prints the one it bound)
auth:
  # tokens: [{name: alice, role: operator, sha256: HEX}]  (observer, operator, admin; HEX from
  #   braccio-gateway --hash-token, the token on stdin). None: open, loopback only.
  token: ""              # deprecated: one admin token named admin; empty: Hello needs no token
log:
  level: info            # trace, debug, info, warn, error, critical, off
arm:
  urdf: ../braccio.urdf  # the arm, for every backend and the planner
  # calibration: {servo_offsets_deg: {M2: -3}}  # an arm's servo offsets (braccio calibrate)
backend:
  kind: twin
  twin:
    scene: ../scenes/default.yaml
    pacing: realtime     # while a job runs: realtime, max (as fast as the CPU allows), or a factor (2.0)
limits:
  max_queue_depth: 16          # queued jobs, the running one not counted (1..10000)
  max_frame_bytes: 1048576     # a request's wire frame
  max_pending_events: 1024     # per client; past it the client is disconnected (SLOW_CONSUMER)
  slow_client_grace_s: 1.0     # to flush a Goodbye before the socket is closed (0.01..60 s)
  accel_deg_s2: 0              # planner's acceleration, servo deg/s^2 (1..1000000); 0 = the servos' own (URDF)
  default_speed_fraction: 0.6  # of the servos' rated speed, when a job gives 0 (0.01..1)
  max_trajectory_waypoints: 2000
  max_trajectory_samples: 20000
  max_job_duration_s: 600      # no job's motion is planned longer (1..3600)
  max_planning_s: 5            # no job takes longer to plan (0.1..60); past it LIMIT_EXCEEDED
  place_tolerance_mm: 5        # a pick/place's object ending farther off warns (0.1..100)
  max_pending_bytes: 8388608   # per client, unread responses and events in bytes (>= 2 x max_frame_bytes)
  max_connections: 4096        # past it a new client is told OVERLOADED
  hello_timeout_s: 10          # a connection must send Hello within this
  frame_timeout_s: 10          # a wire frame begun must be complete within this
  unread_timeout_s: 60         # a client that reads nothing this long while output waits is closed (1..3600)
  max_total_pending_bytes: 268435456  # every client's unread output and half-read input together; past it the largest holders are shed
web:
  # The dashboard (web/) and the WebSocket API at /api: open http://ADDRESS:PORT/ in a browser.
  enabled: true
  address: 127.0.0.1     # loopback only; 0.0.0.0 to serve the network
  port: 0                # 0 = any free port, printed as "web listening on ADDRESS:PORT"; 7448 for a fixed one
  # Only the gateway's own page may open /api (its Origin), and only under localhost or an IP
  # address (its Host: no DNS rebinding). To serve it under a name or embed it elsewhere:
  # allowed_hosts: [braccio.lab.example]            # names the page is reached by ("name:port" for one port)
  # allowed_origins: [https://dash.lab.example]     # other sites' pages that may use the API
