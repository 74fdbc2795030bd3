// Deadline-aware rendering against idle-time decisions, in one process with a real store,
// scheduler and idle tester:
//   1. an animated job rendered in full (the reference frames), allowing idle tests;
//   2. the node idles: trials run until there is nothing left to test;
//   3. the same job again with a deadline at --fraction (0.5) of its predicted full-quality
//      time: met or missed and by how much, each frame's error against the full-quality frame,
//      the decisions each frame used;
//   4. the same with the scene at another path (no stored decisions), for comparison.
//   5. pre-emption: with trials running on that second job's frames, --preemptions (20) tiny
//      jobs are submitted one after another; the latency from each submission to every trial
//      thread stopped is reported (target: p99 <= 1 s).
// Usage: deadline [--scene NAME] [--frames N] [--size WxH] [--spp N] [--fraction F] [--tau T]
//                 [--preemptions N]   (NAME: a bundled scene with frames, animated by default)
#include "server/jobs/deadline.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <absl/strings/str_cat.h>

#include "db/sqlite_job_store.h"
#include "renderer/glraster/gl_raster_device.h"
#include "renderer/io/image_io.h"
#include "renderer/io/resource_manager.h"
#include "server/idle/idle_tester.h"
#include "server/idle/image_metrics.h"
#include "server/jobs/job_manager.h"

namespace fs = std::filesystem;
namespace rs = rendernode::server;
namespace rn = rendernode::renderer;

namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

rs::JobSnapshot WaitForEnd(rs::JobManager& jobs, const std::string& id) {
  for (;;) {
    const absl::StatusOr<rs::JobSnapshot> s = jobs.Get(id);
    if (!s.ok() || (s->job.state != rendernode::db::JobState::kQueued &&
                    s->job.state != rendernode::db::JobState::kRunning)) {
      return s.ok() ? *s : rs::JobSnapshot{};
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

rs::Image Beauty(const std::string& path) {
  const absl::StatusOr<rn::DecodedImage> img = rn::ReadImage(path);
  rs::Image out;
  if (!img.ok()) {
    return out;
  }
  const size_t stride = img->channel_names.size();
  for (size_t i = 0; i < static_cast<size_t>(img->width) * img->height; ++i) {
    out.emplace_back(img->pixels[i * stride], img->pixels[i * stride + 1],
                     img->pixels[i * stride + 2]);
  }
  return out;
}

struct Run {
  double seconds = 0;
  double deadline_in = 0;  // seconds from submission
  rs::JobSnapshot done;
};

Run RenderWithDeadline(rs::JobManager& jobs, rs::JobRequest r, double budget) {
  Run run;
  const double start = Now();
  r.deadline = start + budget;
  run.deadline_in = budget;
  const absl::StatusOr<rs::JobSnapshot> s = jobs.Submit(r);
  if (!s.ok()) {
    std::fprintf(stderr, "submit: %s\n", s.status().ToString().c_str());
    return run;
  }
  run.done = WaitForEnd(jobs, s->job.id);
  run.seconds = Now() - start;
  return run;
}

// Against high-sample references: the full-quality frame's error, this frame's, and what the
// decisions added (independent errors add in quadrature).
void Report(const char* label,
            const Run& run,
            const std::vector<rs::Image>& full,
            const std::vector<rs::Image>& reference,
            double tau) {
  const double over = run.seconds - run.deadline_in;
  std::printf("\n%s: %.2f s for a deadline of %.2f s: %s by %.2f s (%+.0f%%)\n", label, run.seconds,
              run.deadline_in, over <= 0 ? "met" : "missed", std::abs(over),
              100 * over / run.deadline_in);
  std::printf(
      "| frame | seconds | rel_rmse full quality | rel_rmse this | added | <= tau %.3g | "
      "decisions |\n",
      tau);
  std::printf("|---|---|---|---|---|---|---|\n");
  for (size_t i = 0; i < run.done.frames.size(); ++i) {
    const rendernode::db::FrameRecord& f = run.done.frames[i];
    const double ef = i < full.size() ? rs::RelRmse(full[i], reference[i]) : -1;
    const double et = i < full.size() ? rs::RelRmse(Beauty(f.beauty_exr), reference[i]) : -1;
    const double e = std::sqrt(std::max(0.0, et * et - ef * ef));
    std::string used;
    for (const rendernode::db::DecisionRecord& d : rs::DecodeApplied(f.decisions)) {
      absl::StrAppend(&used, used.empty() ? "" : "; ", d.kind == "samples" ? "spp" : d.target, " ",
                      d.from_choice, "->", d.decision);
    }
    if (!rs::DeadlineNote(f.decisions).empty()) {
      absl::StrAppend(&used, used.empty() ? "" : "; ", "(not enough)");
    }
    std::printf("| %d | %.2f | %.4f | %.4f | %.4f | %s | %s |\n", f.frame,
                f.finished_at - f.started_at, ef, et, e, e <= tau ? "yes" : "no",
                used.empty() ? "none" : used.c_str());
  }
}

}  // namespace

int main(int argc, char** argv) {
  int frames = 4, width = 160, height = 90, spp = 32;
  double fraction = 0.5, tau = 0.05;
  int preemptions = 20;
  std::string scene_name = "animated";  // a bundled scene with frames
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--frames")) {
      frames = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--size")) {
      std::sscanf(argv[++i], "%dx%d", &width, &height);
    } else if (!std::strcmp(argv[i], "--spp")) {
      spp = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--fraction")) {
      fraction = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--tau")) {
      tau = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--scene")) {
      scene_name = argv[++i];
    } else if (!std::strcmp(argv[i], "--preemptions")) {
      preemptions = std::atoi(argv[++i]);
    }
  }
  const fs::path dir = fs::temp_directory_path() / absl::StrCat("rendernode-deadline-", getpid());
  fs::create_directories(dir);
  // The scene twice: at its own path (decisions will be stored for it) and at another one.
  const fs::path source = fs::path(RENDERNODE_SOURCE_DIR) / "scenes" / scene_name;
  if (!fs::exists(source / "scene.json")) {
    std::fprintf(stderr, "--scene %s: no %s\n", scene_name.c_str(),
                 (source / "scene.json").c_str());
    return 2;
  }
  fs::copy(source, dir / "elsewhere", fs::copy_options::recursive);
  auto store = rendernode::db::SqliteJobStore::Open((dir / "node.db").string());
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", store.status().ToString().c_str());
    return 1;
  }
  rs::NodeConfig config;
  config.state_dir = (dir / "state").string();
  config.idle.enabled = true;
  config.idle.min_idle_seconds = 0;
  config.idle.tau = tau;
  config.idle.frames_per_choice = 3;
  rn::ResourceManager resources;
  rs::JobManager jobs(**store, resources, config);
  rs::IdleTester idle(**store, jobs, config, rn::MakeGlRasterDevice);
  jobs.SetWorkArrived([&idle] { idle.Preempt(); });
  if (!jobs.Start().ok()) {
    return 1;
  }
  idle.Start();

  rs::JobRequest r;
  r.scene_path = (source / "scene.json").string();
  r.width = width;
  r.height = height;
  r.samples_per_pixel = spp;
  r.frame_start = 1;
  r.frame_end = frames;
  r.allow_idle_tests = true;
  double predicted = 0;
  for (int f = 1; f <= frames; ++f) {
    const absl::StatusOr<rs::FrameEstimate> e = jobs.Estimate(r, f, 1);
    predicted += e.ok() ? e->predicted_seconds : 0;
  }
  const double start = Now();
  const rs::JobSnapshot full = WaitForEnd(jobs, jobs.Submit(r)->job.id);
  const double full_seconds = Now() - start;
  std::vector<rs::Image> quality, reference;
  for (const auto& f : full.frames) {
    quality.push_back(Beauty(f.beauty_exr));
  }
  // References: 8x the samples, their own seed.
  rs::JobRequest high = r;
  high.samples_per_pixel = 8 * spp;
  high.seed = 0x5eed;
  high.allow_idle_tests = false;
  for (const auto& f : WaitForEnd(jobs, jobs.Submit(high)->job.id).frames) {
    reference.push_back(Beauty(f.beauty_exr));
  }
  std::printf("%s scene, %d frames %dx%d at %d spp, tau %.3g\n", scene_name.c_str(), frames, width,
              height, spp, tau);
  std::printf("full quality: %.2f s (cold prediction before it: %.2f render-thread s)\n",
              full_seconds, predicted);

  // Idle time: trials until nothing is left to test.
  const double idle_start = Now();
  for (int quiet = 0; quiet < 20 && Now() - idle_start < 1800;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    const rs::IdleStatus s = idle.Status();
    quiet = s.state == "done" && s.running.empty() ? quiet + 1 : 0;
  }
  const rs::IdleStatus s = idle.Status();
  std::printf("idle trials: %lld in %.1f s\n", static_cast<long long>(s.trials_this_run),
              Now() - idle_start);
  const auto decisions = (*store)->ListDecisions(r.scene_path);
  int recommended = 0;
  std::printf("| decision | error | saves | frames | status |\n|---|---|---|---|---|\n");
  for (const auto& d : decisions.value_or(std::vector<rendernode::db::DecisionRecord>{})) {
    recommended += d.status == rendernode::db::DecisionStatus::kRecommended;
    if (d.target.find(',') == std::string::npos) {  // frames and objects; regions left out
      std::printf("| %s %s: %s -> %s | %.4f | %+.0f%% | %d/%d | %s |\n", d.kind.c_str(),
                  d.target.c_str(), d.from_choice.c_str(), d.decision.c_str(), d.error,
                  100 * d.saved_fraction, d.agreeing, d.frames,
                  std::string(rendernode::db::ToString(d.status)).c_str());
    }
  }
  std::printf("decisions: %zu, %d recommended\n", decisions.ok() ? decisions->size() : 0,
              recommended);

  // The same job against a deadline at `fraction` of its full-quality time, as the node
  // predicts it now (warm, from the frames it rendered), and without stored decisions.
  double warm = 0;
  for (int f = 1; f <= frames; ++f) {
    const absl::StatusOr<rs::FrameEstimate> e = jobs.Estimate(r, f, 1);
    warm += e.ok() ? e->predicted_seconds : 0;
  }
  const int threads = jobs.Status().cores_total;
  const double budget = fraction * warm / threads;
  std::printf(
      "predicted full-quality time now: %.2f render-thread s = %.2f s on %d threads; "
      "deadline %.0f%% of it: %.2f s\n",
      warm, warm / threads, threads, 100 * fraction, budget);
  r.allow_idle_tests = false;
  Report("with decisions", RenderWithDeadline(jobs, r, budget), quality, reference, tau);
  rs::JobRequest elsewhere = r;
  elsewhere.scene_path = (dir / "elsewhere" / "scene.json").string();
  elsewhere.allow_idle_tests = true;  // trials for the pre-emption measurement
  Report("without decisions (same scene at another path)",
         RenderWithDeadline(jobs, elsewhere, budget), quality, reference, tau);

  rs::JobRequest tiny = r;
  tiny.width = tiny.height = 16;
  tiny.samples_per_pixel = 1;
  tiny.frame_end = 1;
  tiny.allow_idle_tests = false;
  int done = 0;
  for (int k = 0; k < preemptions; ++k) {
    const double wait = Now();
    while (idle.Status().running.empty() && Now() - wait < 60) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (idle.Status().running.empty()) {
      break;  // nothing left to pre-empt
    }
    WaitForEnd(jobs, jobs.Submit(tiny)->job.id);
    ++done;
  }
  const rs::IdleStatus p = idle.Status();
  std::printf(
      "\npre-emption: %d jobs submitted while trials ran, %lld pre-emptions; latency "
      "p50 %.3f s, p99 %.3f s, max %.3f s (target p99 <= 1 s)\n",
      done, static_cast<long long>(p.preemptions), p.preempt_p50, p.preempt_p99, p.preempt_max);
  idle.Shutdown();
  jobs.Shutdown();
  std::error_code ec;
  fs::remove_all(dir, ec);
  return 0;
}
