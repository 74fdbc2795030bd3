// SqliteJobStore's DecisionRepository.
#include <chrono>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "db/sqlite_job_store.h"

namespace rendernode::db {
namespace {

constexpr const char* kTrialColumns =
    "id, scene_path, scene_hash, job_id, frame, kind, target, from_choice, to_choice, metric, "
    "tau, error, target_error, ssim, seconds_saved, seconds_spent, renders, method, node, "
    "object_hash, material_hash, visibility_hash, created_at, frame_seconds";

TrialRecord ReadTrial(const Statement& s) {
  TrialRecord t;
  t.id = s.Int(0);
  t.scene_path = s.Text(1);
  t.scene_hash = s.Text(2);
  t.job_id = s.Text(3);
  t.frame = static_cast<int>(s.Int(4));
  t.kind = s.Text(5);
  t.target = s.Text(6);
  t.from_choice = s.Text(7);
  t.to_choice = s.Text(8);
  t.metric = s.Text(9);
  t.tau = s.Double(10);
  t.error = s.Double(11);
  t.target_error = s.Double(12);
  t.ssim = s.Double(13);
  t.seconds_saved = s.Double(14);
  t.seconds_spent = s.Double(15);
  t.renders = static_cast<int>(s.Int(16));
  t.method = s.Text(17);
  t.node = s.Text(18);
  t.object_hash = s.Text(19);
  t.material_hash = s.Text(20);
  t.visibility_hash = s.Text(21);
  t.created_at = s.Double(22);
  t.frame_seconds = s.Double(23);
  return t;
}

constexpr const char* kDecisionColumns =
    "scene_path, scene_hash, kind, target, from_choice, decision, metric, tau, error, "
    "seconds_saved, frames, agreeing, confidence, status, object_hash, material_hash, "
    "visibility_hash, updated_at, saved_fraction";

DecisionRecord ReadDecision(const Statement& s) {
  DecisionRecord d;
  d.scene_path = s.Text(0);
  d.scene_hash = s.Text(1);
  d.kind = s.Text(2);
  d.target = s.Text(3);
  d.from_choice = s.Text(4);
  d.decision = s.Text(5);
  d.metric = s.Text(6);
  d.tau = s.Double(7);
  d.error = s.Double(8);
  d.seconds_saved = s.Double(9);
  d.frames = static_cast<int>(s.Int(10));
  d.agreeing = static_cast<int>(s.Int(11));
  d.confidence = s.Double(12);
  d.status = ParseDecisionStatus(s.Text(13)).value_or(DecisionStatus::kStale);
  d.object_hash = s.Text(14);
  d.material_hash = s.Text(15);
  d.visibility_hash = s.Text(16);
  d.updated_at = s.Double(17);
  d.saved_fraction = s.Double(18);
  return d;
}

}  // namespace

absl::StatusOr<int64_t> SqliteJobStore::InsertTrial(const TrialRecord& t) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare(absl::StrCat(
                          "INSERT INTO trials (", kTrialColumns,
                          ") VALUES (NULL,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)")));
  s.Bind(1, t.scene_path).Bind(2, t.scene_hash).Bind(3, t.job_id).BindInt(4, t.frame);
  s.Bind(5, t.kind).Bind(6, t.target).Bind(7, t.from_choice).Bind(8, t.to_choice);
  s.Bind(9, t.metric).Bind(10, t.tau).Bind(11, t.error).Bind(12, t.target_error);
  s.Bind(13, t.ssim).Bind(14, t.seconds_saved).Bind(15, t.seconds_spent).BindInt(16, t.renders);
  s.Bind(17, t.method).Bind(18, t.node).Bind(19, t.object_hash).Bind(20, t.material_hash);
  s.Bind(21, t.visibility_hash).Bind(22, t.created_at).Bind(23, t.frame_seconds);
  RN_RETURN_IF_ERROR(s.Run());
  RN_ASSIGN_OR_RETURN(Statement id, conn_->Prepare("SELECT last_insert_rowid()"));
  RN_ASSIGN_OR_RETURN(const bool row, id.Step());
  return row ? id.Int(0) : 0;
}

absl::StatusOr<std::vector<TrialRecord>> SqliteJobStore::ListTrials(const std::string& scene_path,
                                                                    int limit) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare(absl::StrCat("SELECT ", kTrialColumns,
                                                  " FROM trials WHERE (?1 = '' OR scene_path = ?1) "
                                                  "ORDER BY id DESC LIMIT ?2")));
  s.Bind(1, scene_path).BindInt(2, limit);
  return s.Collect<TrialRecord>(ReadTrial);
}

absl::StatusOr<std::vector<TrialRecord>> SqliteJobStore::TrialsOf(const std::string& scene_path,
                                                                  const std::string& kind,
                                                                  const std::string& target,
                                                                  const std::string& to_choice) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare(absl::StrCat("SELECT ", kTrialColumns,
                                                  " FROM trials WHERE scene_path = ? AND kind = ? "
                                                  "AND target = ? AND to_choice = ? ORDER BY id")));
  s.Bind(1, scene_path).Bind(2, kind).Bind(3, target).Bind(4, to_choice);
  return s.Collect<TrialRecord>(ReadTrial);
}

absl::StatusOr<TrialTotals> SqliteJobStore::CountTrials() {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("SELECT COUNT(*), TOTAL(seconds_spent) FROM trials"));
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  TrialTotals t;
  if (row) {
    t.trials = s.Int(0);
    t.seconds = s.Double(1);
  }
  return t;
}

absl::Status SqliteJobStore::SaveDecision(const DecisionRecord& d) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare(absl::StrCat(
                                       "INSERT OR REPLACE INTO decisions (", kDecisionColumns,
                                       ") VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)")));
  s.Bind(1, d.scene_path).Bind(2, d.scene_hash).Bind(3, d.kind).Bind(4, d.target);
  s.Bind(5, d.from_choice).Bind(6, d.decision).Bind(7, d.metric).Bind(8, d.tau);
  s.Bind(9, d.error).Bind(10, d.seconds_saved).BindInt(11, d.frames).BindInt(12, d.agreeing);
  s.Bind(13, d.confidence).Bind(14, ToString(d.status)).Bind(15, d.object_hash);
  s.Bind(16, d.material_hash).Bind(17, d.visibility_hash).Bind(18, d.updated_at);
  s.Bind(19, d.saved_fraction);
  return s.Run();
}

absl::StatusOr<std::vector<DecisionRecord>> SqliteJobStore::ListDecisions(
    const std::string& scene_path) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare(absl::StrCat("SELECT ", kDecisionColumns,
                                                  " FROM decisions WHERE scene_path = ? "
                                                  "ORDER BY kind, target, decision")));
  s.Bind(1, scene_path);
  return s.Collect<DecisionRecord>(ReadDecision);
}

absl::StatusOr<std::optional<bool>> SqliteJobStore::GetIdlePermission(
    const std::string& scene_path) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("SELECT allowed FROM idle_permissions WHERE scene_path = ?"));
  s.Bind(1, scene_path);
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  return row ? std::optional<bool>(s.Int(0) != 0) : std::nullopt;
}

absl::Status SqliteJobStore::SetIdlePermission(const std::string& scene_path, bool allowed) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("INSERT INTO idle_permissions (scene_path, allowed, "
                                     "set_at) VALUES (?1, ?2, ?3) ON CONFLICT (scene_path) DO "
                                     "UPDATE SET allowed = ?2, set_at = ?3"));
  const double now =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  return s.Bind(1, scene_path).BindInt(2, allowed ? 1 : 0).Bind(3, now).Run();
}

}  // namespace rendernode::db
