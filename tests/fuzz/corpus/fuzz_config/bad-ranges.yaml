listen: {address: localhost, port: 70000}
limits:
  max_queue_depth: 0
  default_speed_fraction: 1e-15
