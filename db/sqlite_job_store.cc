#include "db/sqlite_job_store.h"

#include <chrono>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"

namespace rendernode::db {
namespace {

// The most frames one job may have, whatever the node's configured limit (a bound on work
// done inside one transaction).
constexpr int64_t kMaxFramesPerJob = 1000000;

// Columns of kJobColumns (ReadJob reads them in order).
constexpr int kJobColumnCount = 32;
constexpr const char* kJobColumns =
    "id, state, name, scene_path, scene_hash, frame_start, frame_end, width, height, "
    "samples_per_pixel, max_depth, seed, filter, output_dir, created_at, started_at, "
    "finished_at, error, subdivision, region_x0, region_y0, region_x1, region_y1, priority, "
    "deadline, memory_limit_bytes, technique, technique_overrides, allow_idle_tests, max_error, "
    "noise_threshold, min_spp";

constexpr const char* kFrameColumns =
    "job_id, frame, state, started_at, finished_at, render_seconds, samples, rays, beauty_exr, "
    "beauty_png, aov_exr, error, mean_r, mean_g, mean_b, pi_exr, techniques, decisions";

JobRecord ReadJob(const Statement& s) {
  JobRecord j;
  j.id = s.Text(0);
  j.state = ParseJobState(s.Text(1)).value_or(JobState::kFailed);
  j.name = s.Text(2);
  j.scene_path = s.Text(3);
  j.scene_hash = s.Text(4);
  j.frame_start = static_cast<int>(s.Int(5));
  j.frame_end = static_cast<int>(s.Int(6));
  j.width = static_cast<int>(s.Int(7));
  j.height = static_cast<int>(s.Int(8));
  j.samples_per_pixel = static_cast<int>(s.Int(9));
  j.max_depth = static_cast<int>(s.Int(10));
  j.seed = static_cast<uint64_t>(s.Int(11));
  j.filter = s.Text(12);
  j.output_dir = s.Text(13);
  j.created_at = s.Double(14);
  j.started_at = s.Double(15);
  j.finished_at = s.Double(16);
  j.error = s.Text(17);
  j.subdivision = s.Text(18);
  j.region_x0 = static_cast<int>(s.Int(19));
  j.region_y0 = static_cast<int>(s.Int(20));
  j.region_x1 = static_cast<int>(s.Int(21));
  j.region_y1 = static_cast<int>(s.Int(22));
  j.priority = static_cast<int>(s.Int(23));
  j.deadline = s.Double(24);
  j.memory_limit_bytes = s.Int(25);
  j.technique = s.Text(26);
  j.technique_overrides = s.Text(27);
  j.allow_idle_tests = s.Int(28) != 0;
  j.max_error = s.Double(29);
  j.noise_threshold = s.Double(30);
  j.min_spp = static_cast<int>(s.Int(31));
  return j;
}

FrameRecord ReadFrame(const Statement& s) {
  FrameRecord f;
  f.job_id = s.Text(0);
  f.frame = static_cast<int>(s.Int(1));
  f.state = ParseFrameState(s.Text(2)).value_or(FrameState::kFailed);
  f.started_at = s.Double(3);
  f.finished_at = s.Double(4);
  f.render_seconds = s.Double(5);
  f.samples = s.Int(6);
  f.rays = s.Int(7);
  f.beauty_exr = s.Text(8);
  f.beauty_png = s.Text(9);
  f.aov_exr = s.Text(10);
  f.error = s.Text(11);
  f.mean_r = s.Double(12);
  f.mean_g = s.Double(13);
  f.mean_b = s.Double(14);
  f.pi_exr = s.Text(15);
  f.techniques = s.Text(16);
  f.decisions = s.Text(17);
  return f;
}

double Now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

absl::StatusOr<std::unique_ptr<SqliteJobStore>> SqliteJobStore::Open(const std::string& path) {
  RN_ASSIGN_OR_RETURN(std::unique_ptr<Connection> conn, Connection::Open(path));
  std::unique_ptr<SqliteJobStore> store(new SqliteJobStore(std::move(conn)));
  RN_RETURN_IF_ERROR(store->Migrate());
  return store;
}

absl::StatusOr<int> SqliteJobStore::SchemaVersionLocked() {
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("SELECT COALESCE(MAX(version), 0) FROM schema_migrations"));
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  return row ? static_cast<int>(s.Int(0)) : 0;
}

absl::StatusOr<int> SqliteJobStore::SchemaVersion() {
  std::lock_guard lock(mu_);
  return SchemaVersionLocked();
}

absl::Status SqliteJobStore::Migrate() {
  std::lock_guard lock(mu_);
  RN_RETURN_IF_ERROR(
      conn_->Exec("CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY, "
                  "name TEXT NOT NULL, applied_at REAL NOT NULL)"));
  RN_ASSIGN_OR_RETURN(const int current, SchemaVersionLocked());
  const int latest = Migrations().back().version;
  if (current > latest) {
    return absl::FailedPreconditionError(absl::StrCat("database schema version ", current,
                                                      " is newer than this rendernoded (", latest,
                                                      "); upgrade rendernoded"));
  }
  for (const Migration& m : Migrations()) {
    if (m.version <= current) {
      continue;
    }
    Transaction tx(*conn_);
    RN_RETURN_IF_ERROR(tx.begin_status());
    RN_RETURN_IF_ERROR(conn_->Exec(m.sql));
    RN_ASSIGN_OR_RETURN(Statement s,
                        conn_->Prepare("INSERT INTO schema_migrations VALUES (?, ?, ?)"));
    RN_RETURN_IF_ERROR(
        s.BindInt(1, m.version).Bind(2, std::string_view(m.name)).Bind(3, Now()).Run());
    RN_RETURN_IF_ERROR(tx.Commit());
  }
  return absl::OkStatus();
}

absl::Status SqliteJobStore::InsertJob(const JobRecord& j) {
  std::lock_guard lock(mu_);
  Transaction tx(*conn_);
  RN_RETURN_IF_ERROR(tx.begin_status());
  RN_ASSIGN_OR_RETURN(
      Statement s,
      conn_->Prepare(absl::StrCat(
          "INSERT INTO jobs (", kJobColumns,
          ") VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)")));
  s.Bind(1, j.id).Bind(2, ToString(j.state)).Bind(3, j.name).Bind(4, j.scene_path);
  s.Bind(5, j.scene_hash).BindInt(6, j.frame_start).BindInt(7, j.frame_end).BindInt(8, j.width);
  s.BindInt(9, j.height).BindInt(10, j.samples_per_pixel).BindInt(11, j.max_depth);
  s.Bind(12, static_cast<int64_t>(j.seed)).Bind(13, j.filter).Bind(14, j.output_dir);
  s.Bind(15, j.created_at).Bind(16, j.started_at).Bind(17, j.finished_at).Bind(18, j.error);
  s.Bind(19, j.subdivision).BindInt(20, j.region_x0).BindInt(21, j.region_y0);
  s.BindInt(22, j.region_x1).BindInt(23, j.region_y1).BindInt(24, j.priority).Bind(25, j.deadline);
  s.Bind(26, j.memory_limit_bytes).Bind(27, j.technique).Bind(28, j.technique_overrides);
  s.BindInt(29, j.allow_idle_tests ? 1 : 0).Bind(30, j.max_error);
  s.Bind(31, j.noise_threshold).BindInt(32, j.min_spp);
  RN_RETURN_IF_ERROR(s.Run());
  RN_ASSIGN_OR_RETURN(Statement row, conn_->Prepare("INSERT INTO frames (job_id, frame, state) "
                                                    "VALUES (?, ?, 'pending')"));
  // 64-bit: a range ending at INT_MAX must end the loop (the job manager bounds ranges; the
  // store does not rely on it).
  if (static_cast<int64_t>(j.frame_end) - j.frame_start >= kMaxFramesPerJob) {
    return absl::InvalidArgumentError(absl::StrCat("frame range ", j.frame_start, "-", j.frame_end,
                                                   " has more than ", kMaxFramesPerJob, " frames"));
  }
  for (int64_t frame = j.frame_start; frame <= j.frame_end; ++frame) {
    RN_RETURN_IF_ERROR(row.Reset().Bind(1, j.id).BindInt(2, static_cast<int>(frame)).Run());
  }
  RN_ASSIGN_OR_RETURN(
      Statement scene,
      conn_->Prepare("INSERT INTO scenes (path, content_hash, first_seen, last_used) VALUES "
                     "(?1, ?2, ?3, ?3) ON CONFLICT (path) DO UPDATE SET content_hash = ?2, "
                     "last_used = ?3"));
  RN_RETURN_IF_ERROR(scene.Bind(1, j.scene_path).Bind(2, j.scene_hash).Bind(3, j.created_at).Run());
  return tx.Commit();
}

absl::StatusOr<std::vector<JobRecord>> SqliteJobStore::QueryJobs(Statement& stmt) {
  std::vector<JobRecord> jobs;
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, stmt.Step());
    if (!row) {
      return jobs;
    }
    jobs.push_back(ReadJob(stmt));
  }
}

absl::StatusOr<JobRecord> SqliteJobStore::GetJob(const std::string& id) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(
      Statement s, conn_->Prepare(absl::StrCat("SELECT ", kJobColumns, " FROM jobs WHERE id = ?")));
  s.Bind(1, id);
  RN_ASSIGN_OR_RETURN(std::vector<JobRecord> jobs, QueryJobs(s));
  if (jobs.empty()) {
    return absl::NotFoundError(absl::StrCat("no job with id \"", id, "\""));
  }
  return jobs.front();
}

absl::StatusOr<std::vector<JobRecord>> SqliteJobStore::ListJobs(int limit,
                                                                std::optional<JobState> state) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(
      Statement s,
      conn_->Prepare(absl::StrCat("SELECT ", kJobColumns,
                                  " FROM jobs WHERE (?1 = '' OR state = ?1) ORDER BY created_at "
                                  "DESC, rowid DESC LIMIT ?2")));
  s.Bind(1, state ? ToString(*state) : std::string_view()).BindInt(2, limit);
  return QueryJobs(s);
}

absl::Status SqliteJobStore::ForEachJob(std::optional<JobState> state,
                                        const std::string& after_id,
                                        int limit,
                                        const std::function<bool(const JobRecord&, int)>& visit) {
  std::lock_guard lock(mu_);
  double after_created = 0;
  int64_t after_rowid = 0;
  if (!after_id.empty()) {
    RN_ASSIGN_OR_RETURN(Statement a,
                        conn_->Prepare("SELECT created_at, rowid FROM jobs WHERE id = ?"));
    a.Bind(1, after_id);
    RN_ASSIGN_OR_RETURN(const bool found, a.Step());
    if (!found) {
      return absl::InvalidArgumentError(
          absl::StrCat("page_token \"", after_id.substr(0, 64), "\" names no job"));
    }
    after_created = a.Double(0);
    after_rowid = a.Int(1);
  }
  // frames_done is kept by a trigger: no per-job frame query (migration 10).
  RN_ASSIGN_OR_RETURN(
      Statement s,
      conn_->Prepare(absl::StrCat(
          "SELECT ", kJobColumns,
          ", frames_done FROM jobs WHERE (?1 = '' OR state = ?1) AND (?3 = '' OR "
          "(created_at, rowid) < (?4, ?5)) ORDER BY created_at DESC, rowid DESC LIMIT ?2")));
  s.Bind(1, state ? ToString(*state) : std::string_view()).BindInt(2, limit).Bind(3, after_id);
  s.Bind(4, after_created).Bind(5, after_rowid);
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) {
      return absl::OkStatus();
    }
    const JobRecord job = ReadJob(s);
    if (!visit(job, static_cast<int>(s.Int(kJobColumnCount)))) {
      return absl::OkStatus();
    }
  }
}

absl::StatusOr<std::vector<JobRecord>> SqliteJobStore::QueuedJobs() {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(
      Statement s,
      conn_->Prepare(absl::StrCat(
          "SELECT ", kJobColumns,
          " FROM jobs WHERE state = 'queued' ORDER BY priority DESC, created_at, rowid")));
  return QueryJobs(s);
}

absl::StatusOr<std::vector<FrameRecord>> SqliteJobStore::ListFrames(const std::string& job_id) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare(absl::StrCat("SELECT ", kFrameColumns,
                                                  " FROM frames WHERE job_id = ? ORDER BY frame")));
  s.Bind(1, job_id);
  std::vector<FrameRecord> frames;
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) {
      return frames;
    }
    frames.push_back(ReadFrame(s));
  }
}

absl::Status SqliteJobStore::SetJobState(const std::string& id,
                                         JobState state,
                                         const std::string& error,
                                         double now) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(
      Statement s,
      conn_->Prepare("UPDATE jobs SET state = ?2, error = ?3, "
                     "started_at = CASE WHEN ?2 = 'running' AND started_at = 0 THEN ?4 ELSE "
                     "started_at END, "
                     "finished_at = CASE WHEN ?2 IN ('succeeded','failed','cancelled') THEN ?4 "
                     "ELSE 0 END WHERE id = ?1"));
  RN_RETURN_IF_ERROR(s.Bind(1, id).Bind(2, ToString(state)).Bind(3, error).Bind(4, now).Run());
  if (conn_->Changes() == 0) {
    return absl::NotFoundError(absl::StrCat("no job with id \"", id, "\""));
  }
  return absl::OkStatus();
}

absl::Status SqliteJobStore::UpdateFrame(const FrameRecord& f) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(
      Statement s,
      conn_->Prepare("UPDATE frames SET state = ?3, started_at = ?4, finished_at = ?5, "
                     "render_seconds = ?6, samples = ?7, rays = ?8, beauty_exr = ?9, "
                     "beauty_png = ?10, aov_exr = ?11, error = ?12, mean_r = ?13, mean_g = ?14, "
                     "mean_b = ?15, pi_exr = ?16, techniques = ?17, decisions = ?18 "
                     "WHERE job_id = ?1 AND frame = ?2"));
  s.Bind(1, f.job_id).BindInt(2, f.frame).Bind(3, ToString(f.state)).Bind(4, f.started_at);
  s.Bind(5, f.finished_at).Bind(6, f.render_seconds).Bind(7, f.samples).Bind(8, f.rays);
  s.Bind(9, f.beauty_exr).Bind(10, f.beauty_png).Bind(11, f.aov_exr).Bind(12, f.error);
  s.Bind(13, f.mean_r).Bind(14, f.mean_g).Bind(15, f.mean_b).Bind(16, f.pi_exr);
  s.Bind(17, f.techniques).Bind(18, f.decisions);
  RN_RETURN_IF_ERROR(s.Run());
  if (conn_->Changes() == 0) {
    return absl::NotFoundError(absl::StrCat("no frame ", f.frame, " in job \"", f.job_id, "\""));
  }
  return absl::OkStatus();
}

absl::Status SqliteJobStore::CancelPendingFrames(const std::string& job_id, double now) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("UPDATE frames SET state = 'cancelled', "
                                                  "finished_at = ?2 WHERE job_id = ?1 AND "
                                                  "state IN ('pending', 'running')"));
  return s.Bind(1, job_id).Bind(2, now).Run();
}

absl::StatusOr<Recovery> SqliteJobStore::RecoverInterrupted(int max_crashes) {
  std::lock_guard lock(mu_);
  Transaction tx(*conn_);
  RN_RETURN_IF_ERROR(tx.begin_status());
  RN_RETURN_IF_ERROR(
      conn_->Exec("UPDATE frames SET crashes = crashes + 1 WHERE state = 'running'"));
  Recovery recovery;
  {
    RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("SELECT job_id, frame, crashes FROM frames "
                                                    "WHERE state = 'running' ORDER BY job_id, "
                                                    "frame"));
    for (;;) {
      RN_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) {
        break;
      }
      CrashedFrame& c = recovery.crashed.emplace_back();
      c.job_id = s.Text(0);
      c.frame = static_cast<int>(s.Int(1));
      c.crashes = static_cast<int>(s.Int(2));
      c.failed = c.crashes > max_crashes;
    }
  }
  for (const CrashedFrame& c : recovery.crashed) {
    if (!c.failed) {
      continue;
    }
    const std::string error =
        absl::StrCat("the daemon died ", c.crashes, " times while rendering frame ", c.frame,
                     " (more than limits.max_frame_crashes = ", max_crashes, "); not run again");
    RN_ASSIGN_OR_RETURN(Statement f, conn_->Prepare("UPDATE frames SET state = 'failed', "
                                                    "error = ?3 WHERE job_id = ?1 AND frame = ?2"));
    RN_RETURN_IF_ERROR(f.Bind(1, c.job_id).BindInt(2, c.frame).Bind(3, error).Run());
    RN_ASSIGN_OR_RETURN(Statement rest, conn_->Prepare("UPDATE frames SET state = 'cancelled' "
                                                       "WHERE job_id = ?1 AND state IN "
                                                       "('pending', 'running')"));
    RN_RETURN_IF_ERROR(rest.Bind(1, c.job_id).Run());
    RN_ASSIGN_OR_RETURN(Statement j, conn_->Prepare("UPDATE jobs SET state = 'failed', error = ?2, "
                                                    "finished_at = ?3 WHERE id = ?1"));
    const double now =
        std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
    RN_RETURN_IF_ERROR(j.Bind(1, c.job_id).Bind(2, error).Bind(3, now).Run());
  }
  RN_RETURN_IF_ERROR(
      conn_->Exec("UPDATE frames SET state = 'pending', started_at = 0 WHERE state = 'running'"));
  RN_RETURN_IF_ERROR(conn_->Exec("UPDATE jobs SET state = 'queued' WHERE state = 'running'"));
  recovery.requeued = static_cast<int>(conn_->Changes());
  RN_RETURN_IF_ERROR(tx.Commit());
  return recovery;
}

absl::StatusOr<std::optional<SceneRecord>> SqliteJobStore::GetScene(const std::string& path) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("SELECT path, content_hash, first_seen, "
                                                  "last_used FROM scenes WHERE path = ?"));
  s.Bind(1, path);
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  if (!row) {
    return std::optional<SceneRecord>();
  }
  return std::optional<SceneRecord>(SceneRecord{s.Text(0), s.Text(1), s.Double(2), s.Double(3)});
}

absl::StatusOr<std::map<JobState, int>> SqliteJobStore::CountJobs() {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("SELECT state, COUNT(*) FROM jobs GROUP BY state"));
  std::map<JobState, int> counts;
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) {
      return counts;
    }
    if (std::optional<JobState> state = ParseJobState(s.Text(0))) {
      counts[*state] = static_cast<int>(s.Int(1));
    }
  }
}

}  // namespace rendernode::db
