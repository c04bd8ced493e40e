#include "braccio/jobs/sqlite_job_store.hpp"

#include <sqlite3.h>
#include <sys/statvfs.h>

#include <cstdio>
#include <sstream>

#include "braccio/api/job_states.hpp"

namespace braccio::gateway {

namespace {
constexpr int kWriterBusyMs = 200;
constexpr int kReaderBusyMs = 2000;

// What to do with a file SQLite cannot read: the gateway will not start on it.
std::string corrupt_advice(const std::filesystem::path& path) {
  const std::string p = path.string();
  return ". It is damaged or not a journal. To start with an empty journal, stop the gateway and "
         "move it aside (mv " +
         p + " " + p +
         ".bad, with its -wal and -shm files); to keep its jobs, recover them "
         "into a new file first (sqlite3 " +
         p + " .recover | sqlite3 " + p + ".recovered, then move that to " + p +
         "). braccio-gateway --check-journal " + p + " reads a journal without starting";
}

bool unreadable(int code) {
  code &= 0xff;
  return code == SQLITE_CORRUPT || code == SQLITE_NOTADB;
}
}  // namespace

// One prepared statement, reset after each use.
class SqliteJobStore::Statement {
 public:
  Statement(const SqliteJobStore& store, const char* sql) : store_(store) {
    if (sqlite3_prepare_v3(store.db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt_, nullptr) !=
        SQLITE_OK)
      store.fail(std::string("cannot prepare \"") + sql + "\"");
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
    return *this;
  }
  void bind(int i, std::int64_t v) { check(sqlite3_bind_int64(stmt_, i, v)); }
  void bind(int i, double v) { check(sqlite3_bind_double(stmt_, i, v)); }
  void bind(int i, const std::string& v) {
    check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
  }
  void bind_blob(int i, const std::string& v) {
    check(sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
  }
  void bind_null(int i) { check(sqlite3_bind_null(stmt_, i)); }
  /// True while there is a row.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    store_.fail("cannot run \"" + std::string(sqlite3_sql(stmt_)) + "\"");
  }
  void run() {
    while (step()) {
    }
  }
  std::int64_t integer(int c) const { return sqlite3_column_int64(stmt_, c); }
  double real(int c) const { return sqlite3_column_double(stmt_, c); }
  bool is_null(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  std::string text(int c) const {
    const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, c));
    return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, c)))
             : std::string();
  }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK) store_.fail("cannot bind a value");
  }
  const SqliteJobStore& store_;
  sqlite3_stmt* stmt_ = nullptr;
};

namespace {

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS jobs(
  job_id INTEGER PRIMARY KEY,
  state INTEGER NOT NULL,             -- braccio.v1.JobState
  submitted_unix_s REAL NOT NULL,
  submitted_by TEXT NOT NULL,
  client_key TEXT,                    -- NULL: none
  backend TEXT NOT NULL,
  start_servo_deg TEXT,               -- "M1,...,M6" when it started, NULL before
  job BLOB NOT NULL,                  -- braccio.v1.Job
  spec BLOB NOT NULL                  -- braccio.v1.JobSpec
);
CREATE UNIQUE INDEX IF NOT EXISTS jobs_by_client_key ON jobs(submitted_by, client_key)
  WHERE client_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs(state);
CREATE TABLE IF NOT EXISTS job_objects(
  job_id INTEGER NOT NULL, name TEXT NOT NULL,
  x_mm REAL, y_mm REAL, z_mm REAL, qw REAL, qx REAL, qy REAL, qz REAL,
  grasp INTEGER,                      -- braccio.v1.GraspState
  PRIMARY KEY(job_id, name));
CREATE TABLE IF NOT EXISTS poses(
  name TEXT PRIMARY KEY,
  pose BLOB NOT NULL                  -- braccio.v1.Pose
);
CREATE TABLE IF NOT EXISTS estops(
  event_id INTEGER PRIMARY KEY AUTOINCREMENT,
  engaged INTEGER NOT NULL, by TEXT NOT NULL, reason TEXT NOT NULL, unix_s REAL NOT NULL);
)sql";

constexpr const char* kRecordColumns =
    "job, spec, client_key, backend, start_servo_deg, job_id FROM jobs";
// Final states, for SQL: every state is_final() names.
constexpr const char* kFinalStates = "(3, 4, 5, 6, 7)";

std::string joined(const std::vector<double>& v) {
  std::string out;
  char buf[32];
  for (std::size_t i = 0; i < v.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%s%.17g", i == 0 ? "" : ",", v[i]);
    out += buf;
  }
  return out;
}

std::vector<double> split(const std::string& text) {
  std::vector<double> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(std::stod(item));
  return out;
}

}  // namespace

SqliteJobStore::SqliteJobStore(const std::filesystem::path& path, Options options)
    : path_(path), options_(options) {
  if (options_.keep_jobs == 0) options_.keep_jobs = 1;
  const int flags =
      options.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  if (sqlite3_open_v2(path.c_str(), &db_, flags | SQLITE_OPEN_NOMUTEX,
                      options.vfs.empty() ? nullptr : options.vfs.c_str()) != SQLITE_OK) {
    const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw JournalError("journal " + path.string() + ": cannot open it: " + why);
  }
  try {
    // Another process may hold the lock for a moment. The gateway writes on its io thread, so a
    // wait there delays every client and the e-stop: a journal locked for longer than
    // kWriterBusyMs is a journal fault (the arm holds, reported), not a stall. A reader
    // (braccio replay) can wait longer.
    sqlite3_busy_timeout(db_, options.read_only ? kReaderBusyMs : kWriterBusyMs);
    if (!options.read_only) {
      exec("PRAGMA journal_mode = WAL");
      exec(options.synchronous == Synchronous::kFull ? "PRAGMA synchronous = FULL"
                                                     : "PRAGMA synchronous = NORMAL");
      exec(("PRAGMA wal_autocheckpoint = " + std::to_string(kWalCheckpointPages)).c_str());
      exec(("PRAGMA journal_size_limit = " + std::to_string(kWalLimitBytes)).c_str());
      exec(kSchema);
      exec("INSERT OR IGNORE INTO meta(key, value) VALUES('schema_version', 1)");
    }
    Statement& version = prepared("SELECT value FROM meta WHERE key = 'schema_version'");
    if (!version.reset().step()) fail("it has no schema version: not a Braccio journal");
    if (version.integer(0) != kSchemaVersion) {
      throw JournalError("journal " + path.string() + ": schema version " +
                         std::to_string(version.integer(0)) + ", this gateway reads " +
                         std::to_string(kSchemaVersion));
    }
    version.reset();
    Statement& max_id = prepared("SELECT COALESCE(MAX(job_id), 0) FROM jobs");
    max_id.reset().step();
    next_id_ = static_cast<std::uint64_t>(max_id.integer(0)) + 1;
    max_id.reset();
  } catch (const JournalError& e) {
    const bool damaged = unreadable(sqlite3_extended_errcode(db_));
    statements_.clear();
    sqlite3_close(db_);
    db_ = nullptr;
    if (damaged) throw JournalError(e.what() + corrupt_advice(path));
    throw;
  } catch (...) {
    statements_.clear();
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

std::string SqliteJobStore::check(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    throw JournalError("journal " + path.string() + ": no such file");
  Options o;
  o.read_only = true;
  SqliteJobStore store(path, o);
  Statement& integrity = store.prepared("PRAGMA integrity_check");
  integrity.reset();
  std::string problems;
  while (integrity.step()) {
    const std::string line = integrity.text(0);
    if (line != "ok") problems += (problems.empty() ? "" : "; ") + line;
  }
  integrity.reset();
  if (!problems.empty())
    throw JournalError("journal " + path.string() + ": the integrity check failed: " + problems +
                       corrupt_advice(path));
  const std::size_t jobs = store.size();
  const std::size_t unfinished = store.unfinished().size();
  return "journal " + path.string() + ": readable, schema " + std::to_string(kSchemaVersion) +
         ", " + std::to_string(jobs) + " job(s), " + std::to_string(unfinished) +
         " unfinished (a start ends them GATEWAY_RESTARTED), " +
         std::to_string(store.bytes_on_disk()) + " bytes with its WAL, next job id " +
         std::to_string(store.next_id_);
}

SqliteJobStore::~SqliteJobStore() {
  statements_.clear();
  sqlite3_close(db_);
}

void SqliteJobStore::fail(const std::string& what) const {
  throw JournalError("journal " + path_.string() + ": " + what + ": " +
                     (db_ ? sqlite3_errmsg(db_) : "not open"));
}

void SqliteJobStore::exec(const char* sql) const {
  char* message = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &message) != SQLITE_OK) {
    const std::string why = message ? message : sqlite3_errmsg(db_);
    sqlite3_free(message);
    throw JournalError("journal " + path_.string() + ": " + why);
  }
}

SqliteJobStore::Statement& SqliteJobStore::prepared(const char* sql) const {
  auto& slot = statements_[sql];
  if (!slot) slot = std::make_unique<Statement>(*this, sql);
  return *slot;
}

void SqliteJobStore::put(const JobRecord& r) {
  const bool finished = is_final(r.job.state());
  exec("BEGIN IMMEDIATE");
  try {
    // The spec and the key only on the first put: a megabyte trajectory is written once.
    Statement& upsert = prepared(
        "INSERT INTO jobs(job_id, state, submitted_unix_s, submitted_by, client_key, backend, "
        "start_servo_deg, job, spec) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9) "
        "ON CONFLICT(job_id) DO UPDATE SET state = excluded.state, backend = excluded.backend, "
        "start_servo_deg = excluded.start_servo_deg, job = excluded.job");
    upsert.reset();
    upsert.bind(1, static_cast<std::int64_t>(r.job.job_id()));
    upsert.bind(2, static_cast<std::int64_t>(r.job.state()));
    upsert.bind(3, r.job.submitted_unix_s());
    upsert.bind(4, r.job.submitted_by());
    if (r.client_key.empty()) {
      upsert.bind_null(5);
    } else {
      upsert.bind(5, r.client_key);
    }
    upsert.bind(6, r.backend);
    if (r.start_servo_deg.empty()) {
      upsert.bind_null(7);
    } else {
      upsert.bind(7, joined(r.start_servo_deg));
    }
    upsert.bind_blob(8, r.job.SerializeAsString());
    upsert.bind_blob(9, r.spec.SerializeAsString());
    upsert.run();
    if (finished && r.job.final_objects_size() > 0) {
      Statement& object = prepared(
          "INSERT OR REPLACE INTO job_objects(job_id, name, x_mm, y_mm, z_mm, qw, qx, qy, qz, "
          "grasp) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
      for (const v1::ObjectTelemetry& o : r.job.final_objects()) {
        object.reset();
        object.bind(1, static_cast<std::int64_t>(r.job.job_id()));
        object.bind(2, o.name());
        const v1::PoseMm& p = o.pose();
        int i = 3;
        for (double v : {p.x_mm(), p.y_mm(), p.z_mm(), p.qw(), p.qx(), p.qy(), p.qz()})
          object.bind(i++, v);
        object.bind(10, static_cast<std::int64_t>(o.grasp()));
        object.run();
      }
    }
    exec("COMMIT");
  } catch (...) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
  if (finished && ++finishes_since_prune_ >= 64) {
    finishes_since_prune_ = 0;
    prune();
  }
}

void SqliteJobStore::prune() {
  // The keep_jobs-th newest finished job's id: finished ones older than it go.
  Statement& cut = prepared(
      "SELECT job_id FROM jobs WHERE state IN (3, 4, 5, 6, 7) ORDER BY job_id DESC LIMIT 1 "
      "OFFSET ?1");
  cut.reset();
  cut.bind(1, static_cast<std::int64_t>(options_.keep_jobs - 1));
  if (!cut.step()) return cut.reset(), void();
  const std::int64_t oldest_kept = cut.integer(0);
  cut.reset();
  exec("BEGIN IMMEDIATE");
  try {
    Statement& objects = prepared(
        "DELETE FROM job_objects WHERE job_id IN (SELECT job_id FROM jobs WHERE job_id < ?1 AND "
        "state IN (3, 4, 5, 6, 7))");
    objects.reset();
    objects.bind(1, oldest_kept);
    objects.run();
    Statement& jobs = prepared("DELETE FROM jobs WHERE job_id < ?1 AND state IN (3, 4, 5, 6, 7)");
    jobs.reset();
    jobs.bind(1, oldest_kept);
    jobs.run();
    exec("COMMIT");
  } catch (...) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

JobRecord SqliteJobStore::read_record(Statement& row, int c) const {
  JobRecord r;
  const std::string job = row.text(c), spec = row.text(c + 1);
  if (!r.job.ParseFromString(job) || !r.spec.ParseFromString(spec))
    fail("job " + std::to_string(row.integer(c + 5)) + " does not parse");
  r.client_key = row.text(c + 2);
  r.backend = row.text(c + 3);
  if (!row.is_null(c + 4)) r.start_servo_deg = split(row.text(c + 4));
  // The job's blob holds its final objects (predicted ones marked); job_objects is their copy
  // for SQL, and the only one for jobs journaled before Job.final_objects existed.
  if (is_final(r.job.state()) && r.job.final_objects_size() == 0) {
    Statement& objects = prepared(
        "SELECT name, x_mm, y_mm, z_mm, qw, qx, qy, qz, grasp FROM job_objects WHERE job_id = ?1 "
        "ORDER BY rowid");
    objects.reset();
    objects.bind(1, static_cast<std::int64_t>(r.job.job_id()));
    while (objects.step()) {
      v1::ObjectTelemetry& o = *r.job.add_final_objects();
      o.set_name(objects.text(0));
      v1::PoseMm* p = o.mutable_pose();
      p->set_x_mm(objects.real(1));
      p->set_y_mm(objects.real(2));
      p->set_z_mm(objects.real(3));
      p->set_qw(objects.real(4));
      p->set_qx(objects.real(5));
      p->set_qy(objects.real(6));
      p->set_qz(objects.real(7));
      o.set_grasp(static_cast<v1::GraspState>(objects.integer(8)));
    }
    objects.reset();
  }
  return r;
}

std::optional<v1::Job> SqliteJobStore::get(std::uint64_t job_id) const {
  Statement& q = prepared("SELECT job FROM jobs WHERE job_id = ?1");
  q.reset();
  q.bind(1, static_cast<std::int64_t>(job_id));
  if (!q.step()) return q.reset(), std::nullopt;
  v1::Job job;
  if (!job.ParseFromString(q.text(0))) fail("job " + std::to_string(job_id) + " does not parse");
  q.reset();
  return job;
}

std::optional<JobRecord> SqliteJobStore::record(std::uint64_t job_id) const {
  static const std::string sql = std::string("SELECT ") + kRecordColumns + " WHERE job_id = ?1";
  Statement& q = prepared(sql.c_str());
  q.reset();
  q.bind(1, static_cast<std::int64_t>(job_id));
  if (!q.step()) return q.reset(), std::nullopt;
  JobRecord r = read_record(q, 0);
  q.reset();
  return r;
}

v1::JobList SqliteJobStore::list(const v1::ListJobs& request) const {
  // The state and time filters in SQL (their columns), the exact check in list_filter_matches.
  std::string sql = "SELECT job FROM jobs WHERE 1";
  if (request.before_job_id() != 0) sql += " AND job_id < ?1";
  if (request.states_size() > 0) {
    sql += " AND state IN (";
    for (int i = 0; i < request.states_size(); ++i)
      sql += (i ? "," : "") + std::to_string(static_cast<int>(request.states(i)));
    sql += ")";
  } else if (!request.include_finished()) {
    sql += std::string(" AND state NOT IN ") + kFinalStates;
  }
  if (request.since_unix_s() > 0.0) sql += " AND submitted_unix_s >= ?2";
  if (request.until_unix_s() > 0.0) sql += " AND submitted_unix_s < ?3";
  sql += " ORDER BY job_id DESC LIMIT ?4";
  // A query of its own: its text varies with the request.
  Statement q(*this, sql.c_str());
  if (request.before_job_id() != 0) q.bind(1, static_cast<std::int64_t>(request.before_job_id()));
  if (request.since_unix_s() > 0.0) q.bind(2, request.since_unix_s());
  if (request.until_unix_s() > 0.0) q.bind(3, request.until_unix_s());
  const std::uint32_t max = page_size(request);
  q.bind(4, static_cast<std::int64_t>(max) + 1);  // one more: is there a next page?
  v1::JobList out;
  while (q.step()) {
    v1::Job job;
    if (!job.ParseFromString(q.text(0))) fail("a job does not parse");
    if (!list_filter_matches(request, job)) continue;
    if (out.jobs_size() == static_cast<int>(max)) {
      out.set_next_before_job_id(out.jobs(out.jobs_size() - 1).job_id());
      break;
    }
    *out.add_jobs() = std::move(job);
  }
  return out;
}

std::optional<JobRecord> SqliteJobStore::find_by_client_key(const std::string& client,
                                                            const std::string& client_key) const {
  static const std::string sql =
      std::string("SELECT ") + kRecordColumns + " WHERE submitted_by = ?1 AND client_key = ?2";
  Statement& q = prepared(sql.c_str());
  q.reset();
  q.bind(1, client);
  q.bind(2, client_key);
  if (!q.step()) return q.reset(), std::nullopt;
  JobRecord r = read_record(q, 0);
  q.reset();
  return r;
}

std::vector<JobRecord> SqliteJobStore::unfinished() const {
  static const std::string sql = std::string("SELECT ") + kRecordColumns + " WHERE state NOT IN " +
                                 kFinalStates + " ORDER BY job_id";
  Statement& q = prepared(sql.c_str());
  q.reset();
  std::vector<JobRecord> out;
  while (q.step()) out.push_back(read_record(q, 0));
  q.reset();
  return out;
}

void SqliteJobStore::record_estop(const EStopEvent& e) {
  Statement& insert =
      prepared("INSERT INTO estops(engaged, by, reason, unix_s) VALUES(?1, ?2, ?3, ?4)");
  insert.reset();
  insert.bind(1, static_cast<std::int64_t>(e.engaged ? 1 : 0));
  insert.bind(2, e.by);
  insert.bind(3, e.reason);
  insert.bind(4, e.unix_s);
  insert.run();  // autocommit: one transaction
}

std::optional<EStopEvent> SqliteJobStore::last_estop() const {
  Statement& q =
      prepared("SELECT engaged, by, reason, unix_s FROM estops ORDER BY event_id DESC LIMIT 1");
  q.reset();
  if (!q.step()) return q.reset(), std::nullopt;
  EStopEvent e{q.integer(0) != 0, q.text(1), q.text(2), q.real(3)};
  q.reset();
  return e;
}

void SqliteJobStore::put_pose(const v1::Pose& pose) {
  Statement& upsert = prepared("INSERT OR REPLACE INTO poses(name, pose) VALUES(?1, ?2)");
  upsert.reset();
  upsert.bind(1, pose.name());
  upsert.bind_blob(2, pose.SerializeAsString());
  upsert.run();  // autocommit: one transaction
}

bool SqliteJobStore::delete_pose(const std::string& name) {
  Statement& erase = prepared("DELETE FROM poses WHERE name = ?1");
  erase.reset();
  erase.bind(1, name);
  erase.run();
  return sqlite3_changes(db_) > 0;
}

std::vector<v1::Pose> SqliteJobStore::poses() const {
  Statement& q = prepared("SELECT pose, name FROM poses ORDER BY name");
  q.reset();
  std::vector<v1::Pose> out;
  while (q.step()) {
    if (!out.emplace_back().ParseFromString(q.text(0)))
      fail("pose '" + q.text(1) + "' does not parse");
  }
  q.reset();
  return out;
}

std::string SqliteJobStore::description() const {
  return "journal " + path_.string() + " (SQLite WAL, synchronous=" +
         (options_.synchronous == Synchronous::kFull ? "FULL" : "NORMAL") + ", keeps " +
         std::to_string(options_.keep_jobs) + " finished jobs)";
}

std::uintmax_t SqliteJobStore::bytes_on_disk() const {
  std::uintmax_t total = 0;
  for (const std::string suffix : {"", "-wal"}) {
    std::error_code ec;
    const std::uintmax_t n = std::filesystem::file_size(path_.string() + suffix, ec);
    if (!ec) total += n;
  }
  return total;
}

std::optional<StoreSpace> SqliteJobStore::space() const {
  StoreSpace s;
  if (options_.free_bytes) {
    s.free_bytes = options_.free_bytes();
  } else {
    struct statvfs fs {};
    const std::filesystem::path dir =
        path_.has_parent_path() ? path_.parent_path() : std::filesystem::path(".");
    // Unprivileged bytes (f_bavail): what the gateway's user may still write.
    if (::statvfs(dir.c_str(), &fs) == 0)
      s.free_bytes = static_cast<std::uint64_t>(fs.f_bavail) * fs.f_frsize;
  }
  std::error_code ec;
  const std::uintmax_t wal = std::filesystem::file_size(path_.string() + "-wal", ec);
  if (!ec) s.wal_bytes = wal;
  return s;
}

void SqliteJobStore::probe() {
  // A real commit: it needs what a job's change needs (a WAL frame, a sync).
  Statement& touch = prepared(
      "INSERT OR REPLACE INTO meta(key, value) VALUES('last_probe_unix_s', "
      "CAST(strftime('%s', 'now') AS INTEGER))");
  touch.reset();
  touch.run();
}

std::size_t SqliteJobStore::size() const {
  Statement& q = prepared("SELECT COUNT(*) FROM jobs");
  q.reset().step();
  const auto n = static_cast<std::size_t>(q.integer(0));
  q.reset();
  return n;
}

}  // namespace braccio::gateway
