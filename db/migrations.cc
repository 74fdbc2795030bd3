#include "db/migrations.h"

namespace rendernode::db {

const std::vector<Migration>& Migrations() {
  static const std::vector<Migration> kMigrations = {
      {1, "jobs, frames and scenes",
       R"sql(
CREATE TABLE scenes (
  path TEXT PRIMARY KEY,
  content_hash TEXT NOT NULL,
  first_seen REAL NOT NULL,
  last_used REAL NOT NULL
);
CREATE TABLE jobs (
  id TEXT PRIMARY KEY,
  state TEXT NOT NULL CHECK (state IN ('queued','running','succeeded','failed','cancelled')),
  name TEXT NOT NULL DEFAULT '',
  scene_path TEXT NOT NULL,
  scene_hash TEXT NOT NULL,
  frame_start INTEGER NOT NULL,
  frame_end INTEGER NOT NULL,
  width INTEGER NOT NULL,
  height INTEGER NOT NULL,
  samples_per_pixel INTEGER NOT NULL,
  max_depth INTEGER NOT NULL,
  seed INTEGER NOT NULL,
  filter TEXT NOT NULL,
  output_dir TEXT NOT NULL,
  created_at REAL NOT NULL,
  started_at REAL NOT NULL DEFAULT 0,
  finished_at REAL NOT NULL DEFAULT 0,
  error TEXT NOT NULL DEFAULT ''
);
CREATE INDEX jobs_by_state ON jobs (state, created_at);
CREATE TABLE frames (
  job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
  frame INTEGER NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('pending','running','done','failed','cancelled')),
  started_at REAL NOT NULL DEFAULT 0,
  finished_at REAL NOT NULL DEFAULT 0,
  render_seconds REAL NOT NULL DEFAULT 0,
  samples INTEGER NOT NULL DEFAULT 0,
  rays INTEGER NOT NULL DEFAULT 0,
  beauty_exr TEXT NOT NULL DEFAULT '',
  beauty_png TEXT NOT NULL DEFAULT '',
  aov_exr TEXT NOT NULL DEFAULT '',
  error TEXT NOT NULL DEFAULT '',
  mean_r REAL NOT NULL DEFAULT 0,
  mean_g REAL NOT NULL DEFAULT 0,
  mean_b REAL NOT NULL DEFAULT 0,
  PRIMARY KEY (job_id, frame)
);
)sql"},
      {2, "performance images",
       R"sql(
ALTER TABLE frames ADD COLUMN pi_exr TEXT NOT NULL DEFAULT '';
CREATE TABLE frame_performance (
  job_id TEXT NOT NULL,
  frame INTEGER NOT NULL,
  channel TEXT NOT NULL,
  sum REAL NOT NULL,
  mean REAL NOT NULL,
  min REAL NOT NULL,
  max REAL NOT NULL,
  p50 REAL NOT NULL,
  p99 REAL NOT NULL,
  PRIMARY KEY (job_id, frame, channel),
  FOREIGN KEY (job_id, frame) REFERENCES frames (job_id, frame) ON DELETE CASCADE
);
)sql"},
      {3, "job subdivision and region",
       R"sql(
ALTER TABLE jobs ADD COLUMN subdivision TEXT NOT NULL DEFAULT 'fixed';
ALTER TABLE jobs ADD COLUMN region_x0 INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN region_y0 INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN region_x1 INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN region_y1 INTEGER NOT NULL DEFAULT 0;
CREATE INDEX jobs_by_scene ON jobs (scene_hash, width, height);
)sql"},
      {4, "cost-model constants",
       R"sql(
CREATE TABLE cost_constants_history (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  scene_hash TEXT NOT NULL,
  machine TEXT NOT NULL,
  t_t REAL NOT NULL,
  t_a REAL NOT NULL,
  k_geo REAL NOT NULL,
  k_mat REAL NOT NULL,
  t_sample REAL NOT NULL,
  source TEXT NOT NULL CHECK (source IN ('fit', 'manager')),
  job_id TEXT NOT NULL DEFAULT '',
  frame INTEGER NOT NULL DEFAULT 0,
  updated_at REAL NOT NULL
);
CREATE INDEX cost_constants_by_scene ON cost_constants_history (scene_hash, machine, id);
)sql"},
      {5, "frame complexity and cost maps",
       R"sql(
CREATE TABLE frame_complexity (
  job_id TEXT NOT NULL,
  frame INTEGER NOT NULL,
  triangles INTEGER NOT NULL,
  leaves INTEGER NOT NULL,
  mean_n_t REAL NOT NULL,
  max_n_t REAL NOT NULL,
  mean_n_a REAL NOT NULL,
  mean_m REAL NOT NULL,
  predicted_seconds REAL NOT NULL,
  measured_seconds REAL NOT NULL,
  feature_seconds REAL NOT NULL,
  width INTEGER NOT NULL,
  height INTEGER NOT NULL,
  cost_map BLOB,
  PRIMARY KEY (job_id, frame),
  FOREIGN KEY (job_id, frame) REFERENCES frames (job_id, frame) ON DELETE CASCADE
);
)sql"},
      {6, "performance-image reuse agreement",
       R"sql(
CREATE TABLE reuse_agreement (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  scene_hash TEXT NOT NULL,
  machine TEXT NOT NULL,
  distance INTEGER NOT NULL,
  agreement REAL NOT NULL
);
CREATE INDEX reuse_agreement_by_scene ON reuse_agreement (scene_hash, machine, id);
)sql"},
      {7, "job priority and deadline",
       R"sql(
ALTER TABLE jobs ADD COLUMN priority INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN deadline REAL NOT NULL DEFAULT 0;
CREATE INDEX jobs_queue ON jobs (state, priority DESC, created_at);
)sql"},
      {8, "node settings and per-job memory limits",
       R"sql(
CREATE TABLE node_settings (
  key TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
ALTER TABLE jobs ADD COLUMN memory_limit_bytes INTEGER NOT NULL DEFAULT 0;
)sql"},
      {9, "crash counts of frames (the crash-loop breaker)",
       R"sql(
ALTER TABLE frames ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0;
)sql"},
      {10, "done-frame counts kept on jobs (listing without frame queries)",
       R"sql(
ALTER TABLE jobs ADD COLUMN frames_done INTEGER NOT NULL DEFAULT 0;
UPDATE jobs SET frames_done =
    (SELECT COUNT(*) FROM frames WHERE frames.job_id = jobs.id AND frames.state = 'done');
CREATE TRIGGER frames_done_count AFTER UPDATE OF state ON frames
    WHEN (NEW.state = 'done') <> (OLD.state = 'done')
BEGIN
  UPDATE jobs SET frames_done = frames_done + (CASE WHEN NEW.state = 'done' THEN 1 ELSE -1 END)
      WHERE id = NEW.job_id;
END;
CREATE INDEX jobs_by_time ON jobs (created_at DESC);
)sql"},
      {11, "techniques of a job (the frame's and per-object overrides)",
       R"sql(
ALTER TABLE jobs ADD COLUMN technique TEXT NOT NULL DEFAULT 'path';
ALTER TABLE jobs ADD COLUMN technique_overrides TEXT NOT NULL DEFAULT '';
)sql"},
      {12, "what each technique rendered of a frame",
       R"sql(
ALTER TABLE frames ADD COLUMN techniques TEXT NOT NULL DEFAULT '';
)sql"},
      {13, "idle-time trials, their decisions, and who allows idle tests",
       R"sql(
ALTER TABLE jobs ADD COLUMN allow_idle_tests INTEGER NOT NULL DEFAULT 0;
CREATE TABLE trials (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  scene_path TEXT NOT NULL,
  scene_hash TEXT NOT NULL,
  job_id TEXT NOT NULL,
  frame INTEGER NOT NULL,
  kind TEXT NOT NULL CHECK (kind IN ('technique','samples')),
  target TEXT NOT NULL,
  from_choice TEXT NOT NULL,
  to_choice TEXT NOT NULL,
  metric TEXT NOT NULL,
  tau REAL NOT NULL,
  error REAL NOT NULL,
  target_error REAL NOT NULL,
  ssim REAL NOT NULL,
  seconds_saved REAL NOT NULL,
  seconds_spent REAL NOT NULL,
  renders INTEGER NOT NULL,
  method TEXT NOT NULL,
  node TEXT NOT NULL,
  object_hash TEXT NOT NULL,
  material_hash TEXT NOT NULL,
  visibility_hash TEXT NOT NULL,
  created_at REAL NOT NULL
);
CREATE INDEX trials_by_scene ON trials (scene_path, id);
CREATE TABLE decisions (
  scene_path TEXT NOT NULL,
  scene_hash TEXT NOT NULL,
  kind TEXT NOT NULL CHECK (kind IN ('technique','samples')),
  target TEXT NOT NULL,
  from_choice TEXT NOT NULL,
  decision TEXT NOT NULL,
  metric TEXT NOT NULL,
  tau REAL NOT NULL,
  error REAL NOT NULL,
  seconds_saved REAL NOT NULL,
  frames INTEGER NOT NULL,
  agreeing INTEGER NOT NULL,
  confidence REAL NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('recommended','rejected','stale')),
  object_hash TEXT NOT NULL,
  material_hash TEXT NOT NULL,
  visibility_hash TEXT NOT NULL,
  updated_at REAL NOT NULL,
  PRIMARY KEY (scene_path, kind, target, decision)
);
CREATE TABLE idle_permissions (
  scene_path TEXT PRIMARY KEY,
  allowed INTEGER NOT NULL,
  set_at REAL NOT NULL
);
)sql"},
      {14, "deadline-aware frames: the error a job accepts, the decisions each frame used",
       R"sql(
ALTER TABLE jobs ADD COLUMN max_error REAL NOT NULL DEFAULT 0;
ALTER TABLE frames ADD COLUMN decisions TEXT NOT NULL DEFAULT '';
ALTER TABLE trials ADD COLUMN frame_seconds REAL NOT NULL DEFAULT 0;
ALTER TABLE decisions ADD COLUMN saved_fraction REAL NOT NULL DEFAULT 0;
)sql"},
      {15, "adaptive sampling: a job's noise threshold and minimum samples per pixel",
       R"sql(
ALTER TABLE jobs ADD COLUMN noise_threshold REAL NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN min_spp INTEGER NOT NULL DEFAULT 0;
)sql"},
  };
  return kMigrations;
}

}  // namespace rendernode::db
