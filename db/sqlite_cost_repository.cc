// SqliteJobStore's CostRepository: performance summaries, reference frames, reuse agreements,
// cost constants and frame complexity.
#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "db/sqlite_job_store.h"

namespace rendernode::db {

absl::StatusOr<std::optional<ReferenceFrame>> SqliteJobStore::FindReferenceFrame(
    const std::string& scene_hash,
    int width,
    int height,
    int frame,
    const std::string& exclude_job,
    int exclude_frame) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(
      Statement s,
      // The samples the frame was rendered with (a deadline may have lowered the job's).
      conn_->Prepare("SELECT j.id, f.frame, CASE WHEN f.samples > 0 THEN f.samples / "
                     "(j.width * j.height) ELSE j.samples_per_pixel END, f.pi_exr, f.aov_exr, "
                     "f.techniques "
                     "FROM frames f "
                     "JOIN jobs j ON j.id = f.job_id WHERE j.scene_hash = ?1 AND j.width = ?2 AND "
                     "j.height = ?3 AND f.state = 'done' AND f.pi_exr != '' AND j.region_x1 = 0 "
                     "AND NOT (f.job_id = ?5 AND f.frame = ?6) "
                     "ORDER BY ABS(f.frame - ?4), f.finished_at DESC LIMIT 1"));
  s.Bind(1, scene_hash).BindInt(2, width).BindInt(3, height).BindInt(4, frame);
  s.Bind(5, exclude_job).BindInt(6, exclude_frame);
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  if (!row) {
    return std::optional<ReferenceFrame>();
  }
  return std::optional<ReferenceFrame>(ReferenceFrame{s.Text(0), static_cast<int>(s.Int(1)),
                                                      static_cast<int>(s.Int(2)), s.Text(5),
                                                      s.Text(3), s.Text(4)});
}

namespace {

constexpr const char* kConstantColumns =
    "scene_hash, machine, t_t, t_a, k_geo, k_mat, t_sample, source, job_id, frame, updated_at";

CostConstantsRecord ReadConstants(const Statement& s) {
  CostConstantsRecord c;
  c.scene_hash = s.Text(0);
  c.machine = s.Text(1);
  c.t_t = s.Double(2);
  c.t_a = s.Double(3);
  c.k_geo = s.Double(4);
  c.k_mat = s.Double(5);
  c.t_sample = s.Double(6);
  c.source = s.Text(7);
  c.job_id = s.Text(8);
  c.frame = static_cast<int>(s.Int(9));
  c.updated_at = s.Double(10);
  return c;
}

}  // namespace

absl::StatusOr<std::vector<CostConstantsRecord>> SqliteJobStore::CostConstantsHistory(
    const std::string& scene_hash, const std::string& machine, int limit) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare(absl::StrCat(
                                       "SELECT ", kConstantColumns,
                                       " FROM cost_constants_history WHERE scene_hash = ? AND "
                                       "machine = ? ORDER BY id DESC LIMIT ?")));
  s.Bind(1, scene_hash).Bind(2, machine).BindInt(3, limit);
  std::vector<CostConstantsRecord> out;
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row)
      return out;
    out.push_back(ReadConstants(s));
  }
}

absl::StatusOr<std::optional<CostConstantsRecord>> SqliteJobStore::GetCostConstants(
    const std::string& scene_hash, const std::string& machine) {
  RN_ASSIGN_OR_RETURN(std::vector<CostConstantsRecord> newest,
                      CostConstantsHistory(scene_hash, machine, 1));
  if (newest.empty()) {
    return std::optional<CostConstantsRecord>();
  }
  return std::optional<CostConstantsRecord>(std::move(newest.front()));
}

absl::Status SqliteJobStore::SaveCostConstants(const CostConstantsRecord& c) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare(absl::StrCat(
                                       "INSERT INTO cost_constants_history (", kConstantColumns,
                                       ") VALUES (?,?,?,?,?,?,?,?,?,?,?)")));
  s.Bind(1, c.scene_hash).Bind(2, c.machine).Bind(3, c.t_t).Bind(4, c.t_a).Bind(5, c.k_geo);
  s.Bind(6, c.k_mat).Bind(7, c.t_sample).Bind(8, c.source).Bind(9, c.job_id).BindInt(10, c.frame);
  s.Bind(11, c.updated_at);
  return s.Run();
}

absl::Status SqliteJobStore::SaveReuseAgreement(const std::string& scene_hash,
                                                const std::string& machine,
                                                int distance,
                                                double agreement) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("INSERT INTO reuse_agreement (scene_hash, "
                                     "machine, distance, agreement) VALUES (?,?,?,?)"));
  return s.Bind(1, scene_hash).Bind(2, machine).BindInt(3, distance).Bind(4, agreement).Run();
}

absl::StatusOr<std::vector<std::pair<double, double>>> SqliteJobStore::ReuseAgreements(
    const std::string& scene_hash, const std::string& machine, int limit) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("SELECT distance, agreement FROM reuse_agreement "
                                                  "WHERE scene_hash = ? AND machine = ? ORDER BY "
                                                  "id DESC LIMIT ?"));
  s.Bind(1, scene_hash).Bind(2, machine).BindInt(3, limit);
  std::vector<std::pair<double, double>> out;
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row)
      return out;
    out.emplace_back(static_cast<double>(s.Int(0)), s.Double(1));
  }
}

absl::Status SqliteJobStore::SaveFrameComplexity(const FrameComplexityRecord& r) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("INSERT OR REPLACE INTO frame_complexity VALUES "
                                                  "(?,?,?,?,?,?,?,?,?,?,?,?,?,?)"));
  s.Bind(1, r.job_id).BindInt(2, r.frame).BindInt(3, r.triangles).BindInt(4, r.leaves);
  s.Bind(5, r.mean_n_t).Bind(6, r.max_n_t).Bind(7, r.mean_n_a).Bind(8, r.mean_m);
  s.Bind(9, r.predicted_seconds).Bind(10, r.measured_seconds).Bind(11, r.feature_seconds);
  s.BindInt(12, r.width).BindInt(13, r.height).BindBlob(14, r.cost_map);
  return s.Run();
}

absl::StatusOr<std::optional<FrameComplexityRecord>> SqliteJobStore::GetFrameComplexity(
    const std::string& job_id, int frame) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("SELECT * FROM frame_complexity WHERE job_id = ? "
                                                  "AND frame = ?"));
  s.Bind(1, job_id).BindInt(2, frame);
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  if (!row) {
    return std::optional<FrameComplexityRecord>();
  }
  FrameComplexityRecord r;
  r.job_id = s.Text(0);
  r.frame = static_cast<int>(s.Int(1));
  r.triangles = static_cast<int>(s.Int(2));
  r.leaves = static_cast<int>(s.Int(3));
  r.mean_n_t = s.Double(4);
  r.max_n_t = s.Double(5);
  r.mean_n_a = s.Double(6);
  r.mean_m = s.Double(7);
  r.predicted_seconds = s.Double(8);
  r.measured_seconds = s.Double(9);
  r.feature_seconds = s.Double(10);
  r.width = static_cast<int>(s.Int(11));
  r.height = static_cast<int>(s.Int(12));
  r.cost_map = s.Blob(13);
  return std::optional<FrameComplexityRecord>(std::move(r));
}

absl::Status SqliteJobStore::SavePerformanceSummary(
    const std::string& job_id, int frame, const std::vector<PerformanceSummary>& channels) {
  std::lock_guard lock(mu_);
  Transaction tx(*conn_);
  RN_RETURN_IF_ERROR(tx.begin_status());
  RN_ASSIGN_OR_RETURN(
      Statement clear,
      conn_->Prepare("DELETE FROM frame_performance WHERE job_id = ? AND frame = ?"));
  RN_RETURN_IF_ERROR(clear.Bind(1, job_id).BindInt(2, frame).Run());
  RN_ASSIGN_OR_RETURN(Statement insert, conn_->Prepare("INSERT INTO frame_performance VALUES "
                                                       "(?, ?, ?, ?, ?, ?, ?, ?, ?)"));
  for (const PerformanceSummary& c : channels) {
    insert.Reset().Bind(1, job_id).BindInt(2, frame).Bind(3, c.channel).Bind(4, c.sum);
    insert.Bind(5, c.mean).Bind(6, c.min).Bind(7, c.max).Bind(8, c.p50).Bind(9, c.p99);
    RN_RETURN_IF_ERROR(insert.Run());
  }
  return tx.Commit();
}

absl::StatusOr<std::vector<PerformanceSummary>> SqliteJobStore::GetPerformanceSummary(
    const std::string& job_id, int frame) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("SELECT channel, sum, mean, min, max, p50, p99 "
                                                  "FROM frame_performance WHERE job_id = ? AND "
                                                  "frame = ? ORDER BY rowid"));
  s.Bind(1, job_id).BindInt(2, frame);
  std::vector<PerformanceSummary> result;
  for (;;) {
    RN_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) {
      return result;
    }
    result.push_back(
        {s.Text(0), s.Double(1), s.Double(2), s.Double(3), s.Double(4), s.Double(5), s.Double(6)});
  }
}

}  // namespace rendernode::db
