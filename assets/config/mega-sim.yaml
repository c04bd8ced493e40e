# The Braccio firmware in simavr, for a user with no board: the gateway starts the build's
# braccio-mega-sim with the firmware ELF as its child, opens the pseudo-terminal it prints and
# drives it as it drives a Mega on /dev/ttyACM0 (stopped with the gateway). Paced to the wall
# clock. Otherwise as mega.yaml.
listen:
  address: 127.0.0.1     # loopback only; 0.0.0.0 to serve the network
  port: 7447             # 0 = any free port (braccio-gateway prints the one it bound)
auth:
  token: ""              # empty: Hello needs no token
log:
  level: warn
arm:
  urdf: ../braccio.urdf  # the arm, for every backend and the planner
backend:
  kind: mega
  mega:
    emulator: {}           # program: PATH (default: this build's braccio-mega-sim), elf: PATH, record: FILE.csv (every pulse)
    preflight: true        # each job first dry-run on a twin copy of the cell (as mega.yaml)
    # cell_scene: default  # the cell for the dry run; without it the table alone plus the job's object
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
