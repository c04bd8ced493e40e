# The real Braccio on its Arduino Mega, flashed with this build's firmware (cmake --build
# BUILD --target flash), on its USB serial port. The gateway waits for the board's banner
# after opening the port (the Mega resets on open), checks the firmware's identify, and
# reconnects by itself when the link is lost. Otherwise as twin.yaml.
listen:
  address: 127.0.0.1     # loopback only; 0.0.0.0 to serve the network
  port: 7447             # 0 = any free port (braccio-gateway prints the one it bound)
# A real arm hurts what it hits: this gateway starts only with a token (or auth.open: true).
# Make one and its hash, then put the hash here and the token in the clients' BRACCIO_TOKEN_FILE:
#   openssl rand -hex 32 > ~/.braccio-token && chmod 600 ~/.braccio-token
#   build/default/gateway/braccio-gateway --hash-token < ~/.braccio-token
auth:
  tokens: []             # [{name: lab, role: admin, sha256: <64 hex digits>}]
  open: false            # true: no token, every local user, process and web page may move the arm
log:
  level: warn
arm:
  urdf: ../braccio.urdf  # the arm, for every backend and the planner
  # calibration: arm-1.yaml  # this arm's servo offsets over the URDF's zeros (braccio calibrate
  #                          # writes it; relative to this file); the firmware takes it at connect
backend:
  kind: mega
  mega:
    device: /dev/ttyACM0   # the Mega's serial port (ls /dev/ttyACM*), 250000 baud 8N1
    # Every job first runs on a twin copy of the cell at full speed, from the arm's commanded
    # pose, with its ball or box put at the pick point; one that grasps nothing, drops the
    # object or puts a link on the table is refused (PREFLIGHT_FAILED) before anything moves.
    preflight: true        # false: no dry run
    # cell_scene: cell.yaml  # the cell's table and objects (relative to this file, or default);
    #                        # without it the default scene's table alone, plus the job's object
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
