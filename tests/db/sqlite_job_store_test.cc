#include "db/sqlite_job_store.h"

#include <gtest/gtest.h>

#include "db/sqlite.h"
#include "tests/test_util.h"

namespace rendernode::db {
namespace {

JobRecord MakeJob(const std::string& id, double created, int first = 1, int last = 3) {
  JobRecord j;
  j.id = id;
  j.name = "shot " + id;
  j.scene_path = "/shows/a/scene.json";
  j.scene_hash = std::string(64, 'a');
  j.frame_start = first;
  j.frame_end = last;
  j.width = 64;
  j.height = 32;
  j.samples_per_pixel = 16;
  j.max_depth = 8;
  j.seed = 1ull << 40;
  j.filter = "box";
  j.output_dir = "/tmp/out";
  j.created_at = created;
  return j;
}

TEST(SqliteJobStoreTest, MigratesAnEmptyDatabaseToTheLatestSchema) {
  testing::TempDir dir;
  const std::string path = dir.File("store.db");
  {
    auto store = SqliteJobStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ(*(*store)->SchemaVersion(), Migrations().back().version);
  }
  // Re-opening applies nothing twice and keeps the data.
  auto store = SqliteJobStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->SchemaVersion(), Migrations().back().version);
  auto conn = Connection::Open(path);
  ASSERT_TRUE(conn.ok());
  auto stmt = (*conn)->Prepare("SELECT COUNT(*) FROM schema_migrations");
  ASSERT_TRUE(stmt.ok());
  ASSERT_TRUE(*stmt->Step());
  EXPECT_EQ(stmt->Int(0), static_cast<int64_t>(Migrations().size()));
  auto mode = (*conn)->Prepare("PRAGMA journal_mode");
  ASSERT_TRUE(mode.ok());
  ASSERT_TRUE(*mode->Step());
  EXPECT_EQ(mode->Text(0), "wal");
}

TEST(SqliteJobStoreTest, MigrationsAreNumberedInOrder) {
  for (size_t i = 0; i < Migrations().size(); ++i) {
    EXPECT_EQ(Migrations()[i].version, static_cast<int>(i + 1));
  }
}

TEST(SqliteJobStoreTest, RecordsReuseAgreements) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store->SaveReuseAgreement("h", "m", 1, 0.9).ok());
  ASSERT_TRUE(store->SaveReuseAgreement("h", "m", 2, 0.8).ok());
  ASSERT_TRUE(store->SaveReuseAgreement("other", "m", 1, 0.1).ok());
  const auto pairs = *store->ReuseAgreements("h", "m", 10);
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0], std::make_pair(2.0, 0.8));  // newest first
}

TEST(SqliteJobStoreTest, RefusesADatabaseFromANewerVersion) {
  testing::TempDir dir;
  const std::string path = dir.File("store.db");
  ASSERT_TRUE(SqliteJobStore::Open(path).ok());
  {
    auto conn = Connection::Open(path);
    ASSERT_TRUE((*conn)->Exec("INSERT INTO schema_migrations VALUES (999, 'future', 0)").ok());
  }
  auto store = SqliteJobStore::Open(path);
  EXPECT_TRUE(absl::IsFailedPrecondition(store.status())) << store.status();
}

TEST(SqliteJobStoreTest, StoresJobsFramesAndScenes) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store->InsertJob(MakeJob("a", 100)).ok());
  ASSERT_TRUE(store->InsertJob(MakeJob("b", 200, 5, 5)).ok());
  EXPECT_TRUE(absl::IsAlreadyExists(store->InsertJob(MakeJob("a", 300))));

  auto a = store->GetJob("a");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->seed, 1ull << 40);
  EXPECT_EQ(a->state, JobState::kQueued);
  EXPECT_TRUE(absl::IsNotFound(store->GetJob("zz").status()));

  auto frames = store->ListFrames("a");
  ASSERT_TRUE(frames.ok());
  ASSERT_EQ(frames->size(), 3u);
  EXPECT_EQ((*frames)[2].frame, 3);
  EXPECT_EQ((*frames)[2].state, FrameState::kPending);

  auto listed = store->ListJobs(10, std::nullopt);
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(listed->size(), 2u);
  EXPECT_EQ((*listed)[0].id, "b");  // newest first
  EXPECT_EQ(store->ListJobs(10, JobState::kRunning)->size(), 0u);
  EXPECT_EQ(store->QueuedJobs()->front().id, "a");  // oldest first

  auto scene = store->GetScene("/shows/a/scene.json");
  ASSERT_TRUE(scene.ok() && scene->has_value());
  EXPECT_EQ((*scene)->content_hash, std::string(64, 'a'));

  FrameRecord f = (*frames)[0];
  f.state = FrameState::kDone;
  f.rays = 123456789012;
  f.beauty_exr = "/tmp/out/x.exr";
  ASSERT_TRUE(store->UpdateFrame(f).ok());
  EXPECT_EQ(store->ListFrames("a")->front().rays, 123456789012);
  f.frame = 99;
  EXPECT_TRUE(absl::IsNotFound(store->UpdateFrame(f)));

  ASSERT_TRUE(store->SetJobState("a", JobState::kFailed, "frame 2: boom", 500).ok());
  a = store->GetJob("a");
  EXPECT_EQ(a->state, JobState::kFailed);
  EXPECT_EQ(a->error, "frame 2: boom");
  EXPECT_DOUBLE_EQ(a->finished_at, 500);
  EXPECT_TRUE(absl::IsNotFound(store->SetJobState("zz", JobState::kFailed, "", 1)));
}

TEST(SqliteJobStoreTest, RecoversJobsInterruptedByACrash) {
  testing::TempDir dir;
  const std::string path = dir.File("store.db");
  {
    auto store = *SqliteJobStore::Open(path);
    ASSERT_TRUE(store->InsertJob(MakeJob("run", 1)).ok());
    ASSERT_TRUE(store->InsertJob(MakeJob("wait", 2)).ok());
    ASSERT_TRUE(store->InsertJob(MakeJob("done", 3, 1, 1)).ok());
    ASSERT_TRUE(store->SetJobState("run", JobState::kRunning, "", 10).ok());
    ASSERT_TRUE(store->SetJobState("done", JobState::kSucceeded, "", 10).ok());
    auto frames = *store->ListFrames("run");
    frames[0].state = FrameState::kDone;
    frames[0].finished_at = 11;
    frames[1].state = FrameState::kRunning;
    ASSERT_TRUE(store->UpdateFrame(frames[0]).ok());
    ASSERT_TRUE(store->UpdateFrame(frames[1]).ok());
    // The process dies here: no clean shutdown, the connection is simply dropped.
  }
  auto store = *SqliteJobStore::Open(path);
  auto recovery = store->RecoverInterrupted(/*max_crashes=*/2);
  ASSERT_TRUE(recovery.ok());
  EXPECT_EQ(recovery->requeued, 1);
  ASSERT_EQ(recovery->crashed.size(), 1u);
  EXPECT_EQ(recovery->crashed[0].crashes, 1);
  EXPECT_FALSE(recovery->crashed[0].failed);
  EXPECT_EQ(store->GetJob("run")->state, JobState::kQueued);
  EXPECT_EQ(store->GetJob("wait")->state, JobState::kQueued);
  EXPECT_EQ(store->GetJob("done")->state, JobState::kSucceeded);
  auto frames = *store->ListFrames("run");
  EXPECT_EQ(frames[0].state, FrameState::kDone);  // a finished frame stays finished
  EXPECT_DOUBLE_EQ(frames[0].finished_at, 11);
  EXPECT_EQ(frames[1].state, FrameState::kPending);
  EXPECT_EQ(frames[2].state, FrameState::kPending);
  const auto queued = *store->QueuedJobs();
  ASSERT_EQ(queued.size(), 2u);
  EXPECT_EQ(queued[0].id, "run");
}

TEST(SqliteJobStoreTest, AFrameRunningAtTooManyCrashesFailsItsJob) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store->InsertJob(MakeJob("loop", 1, 1, 3)).ok());
  for (int crash = 1; crash <= 3; ++crash) {
    ASSERT_TRUE(store->SetJobState("loop", JobState::kRunning, "", 10).ok());
    FrameRecord f = (*store->ListFrames("loop"))[0];
    f.state = FrameState::kRunning;
    ASSERT_TRUE(store->UpdateFrame(f).ok());
    const absl::StatusOr<Recovery> r = store->RecoverInterrupted(/*max_crashes=*/2);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->crashed.size(), 1u);
    EXPECT_EQ(r->crashed[0].crashes, crash);
    EXPECT_EQ(r->crashed[0].failed, crash > 2);
  }
  const JobRecord job = *store->GetJob("loop");
  EXPECT_EQ(job.state, JobState::kFailed);
  EXPECT_NE(job.error.find("died 3 times while rendering frame 1"), std::string::npos) << job.error;
  const auto frames = *store->ListFrames("loop");
  EXPECT_EQ(frames[0].state, FrameState::kFailed);
  EXPECT_EQ(frames[1].state, FrameState::kCancelled);  // never started
}

TEST(SqliteJobStoreTest, RangesEndingAtIntMaxStayBounded) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  JobRecord edge = MakeJob("edge", 1, 2147483645, 2147483647);
  ASSERT_TRUE(store->InsertJob(edge).ok());  // three frames; the loop ends
  EXPECT_EQ(store->ListFrames("edge")->size(), 3u);
  EXPECT_TRUE(
      absl::IsInvalidArgument(store->InsertJob(MakeJob("huge", 2, -2147483647 - 1, 2147483647))));
}

TEST(SqliteJobStoreTest, ListingsCountDoneFramesWithoutReadingThem) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store->InsertJob(MakeJob("a", 1, 1, 4)).ok());
  ASSERT_TRUE(store->InsertJob(MakeJob("b", 2, 1, 2)).ok());
  auto frames = *store->ListFrames("a");
  for (int i : {0, 2}) {
    frames[static_cast<size_t>(i)].state = FrameState::kDone;
    ASSERT_TRUE(store->UpdateFrame(frames[static_cast<size_t>(i)]).ok());
  }
  frames[0].state = FrameState::kPending;  // a done frame reset (counted down again)
  ASSERT_TRUE(store->UpdateFrame(frames[0]).ok());
  auto list = [&](const std::string& after) {
    std::vector<std::pair<std::string, int>> seen;
    EXPECT_TRUE(store
                    ->ForEachJob(std::nullopt, after, 10,
                                 [&](const JobRecord& j, int done) {
                                   seen.emplace_back(j.id, done);
                                   return true;
                                 })
                    .ok());
    return seen;
  };
  EXPECT_EQ(list(""), (std::vector<std::pair<std::string, int>>{{"b", 0}, {"a", 1}}));
  EXPECT_EQ(list("b"), (std::vector<std::pair<std::string, int>>{{"a", 1}}));
  EXPECT_TRUE(absl::IsInvalidArgument(
      store->ForEachJob(std::nullopt, "nope", 10, [](const JobRecord&, int) { return true; })));
}

TEST(SqliteJobStoreTest, CancelPendingFramesLeavesFinishedOnes) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store->InsertJob(MakeJob("a", 1)).ok());
  auto frames = *store->ListFrames("a");
  frames[0].state = FrameState::kDone;
  ASSERT_TRUE(store->UpdateFrame(frames[0]).ok());
  ASSERT_TRUE(store->CancelPendingFrames("a", 5).ok());
  frames = *store->ListFrames("a");
  EXPECT_EQ(frames[0].state, FrameState::kDone);
  EXPECT_EQ(frames[1].state, FrameState::kCancelled);
  EXPECT_EQ(frames[2].state, FrameState::kCancelled);
}

TEST(SqliteJobStoreTest, StoresPerformanceSummaries) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store->InsertJob(MakeJob("a", 1)).ok());
  EXPECT_TRUE(store->GetPerformanceSummary("a", 2)->empty());
  ASSERT_TRUE(
      store
          ->SavePerformanceSummary(
              "a", 2, {{"time", 1.5, 0.1, 0, 2, 0.1, 1.9}, {"rays", 1e6, 12, 1, 90, 10, 80}})
          .ok());
  // Saving again replaces, it does not append.
  ASSERT_TRUE(
      store
          ->SavePerformanceSummary(
              "a", 2, {{"time", 2.5, 0.2, 0, 3, 0.2, 2.9}, {"rays", 2e6, 24, 2, 91, 11, 81}})
          .ok());
  auto got = store->GetPerformanceSummary("a", 2);
  ASSERT_TRUE(got.ok());
  ASSERT_EQ(got->size(), 2u);
  EXPECT_EQ((*got)[0].channel, "time");
  EXPECT_DOUBLE_EQ((*got)[0].sum, 2.5);
  EXPECT_DOUBLE_EQ((*got)[1].p99, 81);
  // The frame's PI path is stored with the frame.
  auto frames = *store->ListFrames("a");
  frames[1].pi_exr = "/tmp/out/a.0002.pi.exr";
  ASSERT_TRUE(store->UpdateFrame(frames[1]).ok());
  EXPECT_EQ(store->ListFrames("a")->at(1).pi_exr, "/tmp/out/a.0002.pi.exr");
  // A summary needs its frame.
  EXPECT_FALSE(store->SavePerformanceSummary("a", 99, {{"time", 1, 1, 1, 1, 1, 1}}).ok());
}

TEST(SqliteJobStoreTest, MigratesAVersionOneDatabaseKeepingItsJobs) {
  testing::TempDir dir;
  const std::string path = dir.File("store.db");
  {
    // Build a version-1 database by hand, as the first release left it.
    auto conn = *Connection::Open(path);
    ASSERT_TRUE(conn->Exec("CREATE TABLE schema_migrations (version INTEGER PRIMARY KEY, name TEXT "
                           "NOT NULL, applied_at REAL NOT NULL)")
                    .ok());
    ASSERT_TRUE(conn->Exec(Migrations()[0].sql).ok());
    ASSERT_TRUE(conn->Exec("INSERT INTO schema_migrations VALUES (1, 'v1', 0)").ok());
    ASSERT_TRUE(conn->Exec("INSERT INTO jobs (id, state, scene_path, scene_hash, frame_start, "
                           "frame_end, width, height, samples_per_pixel, max_depth, seed, filter, "
                           "output_dir, created_at) VALUES ('old', 'succeeded', '/s.json', 'h', 1, "
                           "1, 8, 8, 1, 1, 0, 'box', '/o', 1)")
                    .ok());
    ASSERT_TRUE(
        conn->Exec("INSERT INTO frames (job_id, frame, state) VALUES ('old', 1, 'done')").ok());
  }
  auto store = SqliteJobStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->SchemaVersion(), Migrations().back().version);
  EXPECT_EQ((*store)->GetJob("old")->state, JobState::kSucceeded);
  EXPECT_EQ((*store)->GetJob("old")->subdivision, "fixed");
  EXPECT_EQ((*store)->ListFrames("old")->front().pi_exr, "");
}

TEST(SqliteJobStoreTest, FindsTheNearestRenderedFrameOfAScene) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  JobRecord a = MakeJob("a", 1, 1, 10);
  a.subdivision = "quadtree";
  ASSERT_TRUE(store->InsertJob(a).ok());
  EXPECT_EQ(store->GetJob("a")->subdivision, "quadtree");
  EXPECT_FALSE(store->FindReferenceFrame(a.scene_hash, 64, 32, 5)->has_value());
  auto frames = *store->ListFrames("a");
  for (int i : {1, 7}) {
    frames[static_cast<size_t>(i)].state = FrameState::kDone;
    frames[static_cast<size_t>(i)].pi_exr = "/pi/" + std::to_string(i + 1);
    frames[static_cast<size_t>(i)].aov_exr = "/aov/" + std::to_string(i + 1);
    ASSERT_TRUE(store->UpdateFrame(frames[static_cast<size_t>(i)]).ok());
  }
  auto near6 = store->FindReferenceFrame(a.scene_hash, 64, 32, 6);
  ASSERT_TRUE(near6.ok() && near6->has_value());
  EXPECT_EQ((*near6)->frame, 8);
  EXPECT_EQ((*near6)->pi_exr, "/pi/8");
  EXPECT_EQ((*near6)->samples_per_pixel, 16);
  EXPECT_EQ((*store->FindReferenceFrame(a.scene_hash, 64, 32, 3))->frame, 2);
  // The frame itself can be excluded (when measuring how well others predict it).
  EXPECT_EQ((*store->FindReferenceFrame(a.scene_hash, 64, 32, 2, "a", 2))->frame, 8);
  // Another resolution or scene has no reference.
  EXPECT_FALSE(store->FindReferenceFrame(a.scene_hash, 128, 32, 6)->has_value());
  EXPECT_FALSE(store->FindReferenceFrame("other", 64, 32, 6)->has_value());
}

TEST(SqliteJobStoreTest, KeepsCostConstantsWithTheirHistory) {
  testing::TempDir dir;
  auto store = *SqliteJobStore::Open(dir.File("store.db"));
  EXPECT_FALSE(store->GetCostConstants("h", "node1")->has_value());
  CostConstantsRecord c;
  c.scene_hash = "h";
  c.machine = "node1";
  c.t_t = 1e-6;
  c.source = "fit";
  c.job_id = "a";
  c.frame = 3;
  ASSERT_TRUE(store->SaveCostConstants(c).ok());
  c.t_t = 2e-6;
  c.source = "manager";
  ASSERT_TRUE(store->SaveCostConstants(c).ok());
  c.source = "guess";
  EXPECT_FALSE(store->SaveCostConstants(c).ok());  // the schema checks the source
  auto now = store->GetCostConstants("h", "node1");
  ASSERT_TRUE(now.ok() && now->has_value());
  EXPECT_DOUBLE_EQ((*now)->t_t, 2e-6);
  EXPECT_EQ((*now)->source, "manager");
  const auto history = *store->CostConstantsHistory("h", "node1", 10);
  ASSERT_EQ(history.size(), 2u);
  EXPECT_EQ(history[1].source, "fit");
  EXPECT_EQ(history[1].frame, 3);
  EXPECT_FALSE(store->GetCostConstants("h", "node2")->has_value());  // per machine
}

TEST(SqliteJobStoreTest, UnopenableDatabaseIsUnavailable) {
  auto store = SqliteJobStore::Open("/proc/rendernode/none/store.db");
  EXPECT_TRUE(absl::IsUnavailable(store.status())) << store.status();
}

TEST(RecordsTest, StatesRoundTrip) {
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed,
                     JobState::kCancelled}) {
    EXPECT_EQ(ParseJobState(ToString(s)), s);
  }
  for (FrameState s : {FrameState::kPending, FrameState::kRunning, FrameState::kDone,
                       FrameState::kFailed, FrameState::kCancelled}) {
    EXPECT_EQ(ParseFrameState(ToString(s)), s);
  }
  EXPECT_FALSE(ParseJobState("bogus").has_value());
}

}  // namespace
}  // namespace rendernode::db

namespace rendernode::db {
namespace {

TEST(DecisionRepositoryTest, StoresTrialsDecisionsAndIdlePermissions) {
  testing::TempDir dir;
  auto store = SqliteJobStore::Open(dir.File("store.db"));
  ASSERT_TRUE(store.ok()) << store.status();
  SqliteJobStore& s = **store;
  // A job remembers whether its submitter allows idle tests.
  JobRecord j = MakeJob("j1", 1);
  j.allow_idle_tests = true;
  j.noise_threshold = 0.025;  // and its adaptive sampling
  j.min_spp = 24;
  ASSERT_TRUE(s.InsertJob(j).ok());
  EXPECT_TRUE(s.GetJob("j1")->allow_idle_tests);
  EXPECT_EQ(s.GetJob("j1")->noise_threshold, 0.025);
  EXPECT_EQ(s.GetJob("j1")->min_spp, 24);
  EXPECT_FALSE(*s.GetIdlePermission("/shows/a/scene.json"));
  ASSERT_TRUE(s.SetIdlePermission("/shows/a/scene.json", false).ok());
  EXPECT_EQ(*s.GetIdlePermission("/shows/a/scene.json"), std::optional<bool>(false));
  ASSERT_TRUE(s.SetIdlePermission("/shows/a/scene.json", true).ok());
  EXPECT_EQ(*s.GetIdlePermission("/shows/a/scene.json"), std::optional<bool>(true));

  TrialRecord t;
  t.scene_path = "/shows/a/scene.json";
  t.job_id = "j1";
  t.frame = 2;
  t.kind = "technique";
  t.target = "floor";
  t.from_choice = "path";
  t.to_choice = "irradiance_cache";
  t.metric = "rel_rmse";
  t.tau = 0.05;
  t.error = 0.01;
  t.target_error = 0.03;
  t.seconds_saved = 1.5;
  t.seconds_spent = 4;
  t.material_hash = "m1";
  const absl::StatusOr<int64_t> first = s.InsertTrial(t);
  ASSERT_TRUE(first.ok()) << first.status();
  t.frame = 3;
  t.to_choice = "vpl";
  const absl::StatusOr<int64_t> second = s.InsertTrial(t);
  ASSERT_TRUE(second.ok());
  EXPECT_GT(*second, *first);
  t.scene_path = "/shows/b/scene.json";
  ASSERT_TRUE(s.InsertTrial(t).ok());
  EXPECT_EQ(s.ListTrials("", 10)->size(), 3u);
  const std::vector<TrialRecord> a = *s.ListTrials("/shows/a/scene.json", 10);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0].to_choice, "vpl");  // newest first
  EXPECT_EQ(a[1].target_error, 0.03);
  EXPECT_EQ(a[1].material_hash, "m1");
  EXPECT_EQ(s.TrialsOf("/shows/a/scene.json", "technique", "floor", "vpl")->size(), 1u);
  EXPECT_EQ(s.CountTrials()->trials, 3);
  EXPECT_DOUBLE_EQ(s.CountTrials()->seconds, 12);

  DecisionRecord d;
  d.scene_path = "/shows/a/scene.json";
  d.kind = "technique";
  d.target = "floor";
  d.from_choice = "path";
  d.decision = "irradiance_cache";
  d.status = DecisionStatus::kRecommended;
  d.frames = 2;
  d.agreeing = 2;
  ASSERT_TRUE(s.SaveDecision(d).ok());
  d.status = DecisionStatus::kStale;  // the same key: replaced
  ASSERT_TRUE(s.SaveDecision(d).ok());
  const std::vector<DecisionRecord> ds = *s.ListDecisions("/shows/a/scene.json");
  ASSERT_EQ(ds.size(), 1u);
  EXPECT_EQ(ds[0].status, DecisionStatus::kStale);
  EXPECT_EQ(ds[0].agreeing, 2);
  EXPECT_TRUE(s.ListDecisions("/shows/b/scene.json")->empty());
}

}  // namespace
}  // namespace rendernode::db
