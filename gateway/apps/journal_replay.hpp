#pragma once
// braccio replay: jobs recorded in a gateway's journal run again on a twin gateway, each
// outcome compared with the recorded one (state, error, where the objects ended).
//
// For each job, oldest first: the arm is first brought to the job's recorded start pose (a
// joint move), then the job's spec is submitted as it was. The twin's objects are wherever the
// replays before left them (a fresh twin: the scene's start), so a range of jobs replays their
// chain and a single job shows what it does on its own. Only a twin: a gateway whose Welcome
// names another backend is refused, the journal is opened read-only.
//
// Exit status: 0 every outcome as recorded, 2 one differs at least, 1 an error (no such job,
// not a journal, not a twin), 3 no gateway.

#include <cstdint>
#include <string>
#include <vector>

#include "braccio/client/client.hpp"

namespace braccio {

struct ReplayOptions {
  std::string journal;                 // the journal file (STATE_DIR/journal.sqlite3)
  std::vector<std::uint64_t> job_ids;  // these jobs, or:
  double since_unix_s = 0.0;           // the jobs submitted in [since, until) (0 = no bound)
  double until_unix_s = 0.0;
  double tolerance_mm = 10.0;  // an object ending farther than this from its record differs
};

int replay_journal(const ReplayOptions& options, const Client::Options& gateway);

}  // namespace braccio
