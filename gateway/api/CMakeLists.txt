# api: the wire (framing, protocol constants, Error, job-state helpers). Proto only.
braccio_room(api
  SOURCES src/wire_frame.cpp src/job_states.cpp
  PUBLIC braccio::proto)
