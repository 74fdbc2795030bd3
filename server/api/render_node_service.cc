#include "server/api/render_node_service.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <new>
#include <string>
#include <thread>

#include <absl/strings/numbers.h>
#include <absl/strings/str_split.h>
#include <sys/stat.h>
#include <sys/sysinfo.h>

#include "common/status_macros.h"
#include "server/api/rpc_guard.h"
#include "server/bundles/output_dir.h"
#include "server/jobs/deadline.h"
#include "server/node/host_info.h"
#include "server/node/logging.h"

#ifndef RENDERNODE_VERSION
#define RENDERNODE_VERSION "unknown"
#endif

namespace rendernode::server {
namespace {

v1::JobState ToProto(db::JobState s) {
  switch (s) {
    case db::JobState::kQueued:
      return v1::JOB_STATE_QUEUED;
    case db::JobState::kRunning:
      return v1::JOB_STATE_RUNNING;
    case db::JobState::kSucceeded:
      return v1::JOB_STATE_SUCCEEDED;
    case db::JobState::kFailed:
      return v1::JOB_STATE_FAILED;
    case db::JobState::kCancelled:
      return v1::JOB_STATE_CANCELLED;
  }
  return v1::JOB_STATE_UNSPECIFIED;
}

v1::FrameState ToProto(db::FrameState s) {
  switch (s) {
    case db::FrameState::kPending:
      return v1::FRAME_STATE_PENDING;
    case db::FrameState::kRunning:
      return v1::FRAME_STATE_RUNNING;
    case db::FrameState::kDone:
      return v1::FRAME_STATE_DONE;
    case db::FrameState::kFailed:
      return v1::FRAME_STATE_FAILED;
    case db::FrameState::kCancelled:
      return v1::FRAME_STATE_CANCELLED;
  }
  return v1::FRAME_STATE_UNSPECIFIED;
}

std::optional<db::JobState> FromProto(v1::JobState s) {
  switch (s) {
    case v1::JOB_STATE_QUEUED:
      return db::JobState::kQueued;
    case v1::JOB_STATE_RUNNING:
      return db::JobState::kRunning;
    case v1::JOB_STATE_SUCCEEDED:
      return db::JobState::kSucceeded;
    case v1::JOB_STATE_FAILED:
      return db::JobState::kFailed;
    case v1::JOB_STATE_CANCELLED:
      return db::JobState::kCancelled;
    default:
      return std::nullopt;
  }
}

bool IsFrameFinished(db::FrameState s) {
  return s == db::FrameState::kDone || s == db::FrameState::kFailed ||
         s == db::FrameState::kCancelled;
}

// The events between two snapshots of the same job, in a sensible order.
std::vector<v1::JobEvent> Diff(const JobSnapshot& before, const JobSnapshot& after) {
  std::vector<v1::JobEvent> events;
  auto event = [&](v1::JobEvent::Kind kind, int frame) {
    v1::JobEvent e;
    e.set_kind(kind);
    e.set_frame(frame);
    events.push_back(std::move(e));
  };
  if (before.job.state != after.job.state && after.job.state == db::JobState::kRunning) {
    event(v1::JobEvent::KIND_STATE_CHANGED, 0);
  }
  const int before_frame = before.live ? before.live->frame : 0;
  if (after.live && after.live->frame != before_frame) {
    event(v1::JobEvent::KIND_FRAME_STARTED, after.live->frame);
  }
  if (after.live &&
      (!before.live || after.live->tiles_done != before.live->tiles_done ||
       after.live->frame != before.live->frame) &&
      after.live->tiles_done > 0) {
    event(v1::JobEvent::KIND_TILE_DONE, after.live->frame);
  }
  std::map<int, db::FrameState> old_states;
  for (const db::FrameRecord& f : before.frames) {
    old_states[f.frame] = f.state;
  }
  for (const db::FrameRecord& f : after.frames) {
    if (IsFrameFinished(f.state) && !IsFrameFinished(old_states[f.frame])) {
      event(v1::JobEvent::KIND_FRAME_DONE, f.frame);
    }
  }
  if (before.job.state != after.job.state && after.job.state != db::JobState::kRunning) {
    event(v1::JobEvent::KIND_STATE_CHANGED, 0);
  }
  return events;
}

void FillProgress(const JobSnapshot& snap, v1::JobEvent* e) {
  ToProto(snap, e->mutable_job());
  if (snap.live) {
    if (e->frame() == 0) {
      e->set_frame(snap.live->frame);
    }
    if (e->frame() == snap.live->frame) {
      e->set_tiles_done(snap.live->tiles_done);
      e->set_tiles_total(snap.live->tiles_total);
      e->set_samples_done(snap.live->samples_done);
      e->set_samples_total(snap.live->samples_total);
      e->set_frame_progress(snap.live->samples_total > 0
                                ? static_cast<double>(snap.live->samples_done) /
                                      static_cast<double>(snap.live->samples_total)
                                : 0.0);
    }
  }
  if (e->kind() == v1::JobEvent::KIND_FRAME_DONE) {
    e->set_frame_progress(1.0);
  }
}

// Converts a manager result into the reply, or passes its error on.
absl::Status Reply(const absl::StatusOr<JobSnapshot>& snap, v1::Job* job);

}  // namespace

void ToProto(const JobSnapshot& snap, v1::Job* job) {
  const db::JobRecord& r = snap.job;
  job->set_id(r.id);
  job->set_state(ToProto(r.state));
  v1::JobSettings* s = job->mutable_settings();
  s->set_scene_path(r.scene_path);
  s->set_scene_hash(r.scene_hash);
  s->set_frame_start(r.frame_start);
  s->set_frame_end(r.frame_end);
  s->set_width(r.width);
  s->set_height(r.height);
  s->set_samples_per_pixel(r.samples_per_pixel);
  s->set_max_depth(r.max_depth);
  s->set_seed(r.seed);
  s->set_output_dir(r.output_dir);
  s->set_filter(r.filter == "gaussian" ? v1::PIXEL_FILTER_GAUSSIAN : v1::PIXEL_FILTER_BOX);
  s->set_name(r.name);
  s->set_priority(r.priority);
  s->set_deadline(r.deadline);
  s->set_memory_limit_mb(r.memory_limit_bytes >> 20);
  s->set_technique(r.technique);
  s->set_allow_idle_tests(r.allow_idle_tests);
  s->set_max_error(r.max_error);
  s->set_noise_threshold(r.noise_threshold);
  s->set_min_spp(r.min_spp);
  for (const auto& [object, technique] : DecodeTechniqueOverrides(r.technique_overrides)) {
    v1::TechniqueOverride* o = s->add_technique_overrides();
    o->set_object(object);
    o->set_technique(technique);
  }
  switch (renderer::ParseSubdivision(r.subdivision)) {
    case renderer::Subdivision::kFixed:
      s->set_subdivision(v1::SUBDIVISION_FIXED);
      break;
    case renderer::Subdivision::kQuadTree:
      s->set_subdivision(v1::SUBDIVISION_QUAD_TREE);
      break;
    case renderer::Subdivision::kKdTree:
      s->set_subdivision(v1::SUBDIVISION_KD_TREE);
      break;
    case renderer::Subdivision::kSortedPixels:
      s->set_subdivision(v1::SUBDIVISION_SORTED_PIXELS);
      break;
  }
  if (r.region_x1 > r.region_x0) {
    v1::Region* region = s->mutable_region();
    region->set_x0(r.region_x0);
    region->set_y0(r.region_y0);
    region->set_x1(r.region_x1);
    region->set_y1(r.region_y1);
  }
  job->set_created_at(r.created_at);
  job->set_started_at(r.started_at);
  job->set_finished_at(r.finished_at);
  job->set_error(r.error);
  for (const db::FrameRecord& f : snap.frames) {
    v1::Frame* frame = job->add_frames();
    frame->set_frame(f.frame);
    frame->set_state(ToProto(f.state));
    frame->set_started_at(f.started_at);
    frame->set_finished_at(f.finished_at);
    frame->set_render_seconds(f.render_seconds);
    frame->set_samples(f.samples);
    frame->set_rays(f.rays);
    frame->set_beauty_exr(f.beauty_exr);
    frame->set_beauty_png(f.beauty_png);
    frame->set_aov_exr(f.aov_exr);
    frame->set_performance_exr(f.pi_exr);
    for (const absl::string_view line : absl::StrSplit(f.techniques, '\n', absl::SkipEmpty())) {
      const std::vector<std::string> parts = absl::StrSplit(line, ' ');
      int64_t pixels = 0;
      double seconds = 0;
      if (parts.size() == 3 && absl::SimpleAtoi(parts[1], &pixels) &&
          absl::SimpleAtod(parts[2], &seconds)) {
        v1::FrameTechnique* t = frame->add_techniques();
        t->set_technique(parts[0]);
        t->set_pixels(pixels);
        t->set_seconds(seconds);
      }
    }
    for (const db::DecisionRecord& d : DecodeApplied(f.decisions)) {
      v1::AppliedDecision* a = frame->add_decisions();
      a->set_kind(d.kind);
      a->set_target(d.target);
      a->set_from_choice(d.from_choice);
      a->set_to_choice(d.decision);
      a->set_error(d.error);
      a->set_saved_fraction(d.saved_fraction);
    }
    frame->set_deadline_note(DeadlineNote(f.decisions));
    frame->set_error(f.error);
    frame->set_mean_r(f.mean_r);
    frame->set_mean_g(f.mean_g);
    frame->set_mean_b(f.mean_b);
  }
  job->set_frames_done(snap.frames_done);
  // From the range: listings carry no frames, and a job has one frame row per frame of it.
  job->set_frames_total(r.frame_end - r.frame_start + 1);
  job->set_progress(snap.progress);
  job->set_eta_seconds(snap.eta_seconds);
}

namespace {

absl::Status Reply(const absl::StatusOr<JobSnapshot>& snap, v1::Job* job) {
  if (!snap.ok()) {
    return snap.status();
  }
  ToProto(*snap, job);
  return absl::OkStatus();
}

}  // namespace

grpc::Status RenderNodeService::SubmitJob(grpc::ServerContext* context,
                                          const v1::SubmitJobRequest* request,
                                          v1::SubmitJobResponse* response) {
  return Guard(auth_, metrics_, context, "SubmitJob", [&]() -> absl::Status {
    if (request->width() < 0 || request->height() < 0 || request->samples_per_pixel() < 0 ||
        request->max_depth() < 0) {
      return absl::InvalidArgumentError(
          "width, height, samples_per_pixel and max_depth must not be negative");
    }
    JobRequest r;
    r.scene_path = request->scene_path();
    r.frame_start = request->frame_start();
    r.frame_end = request->frame_end();
    r.width = request->width();
    r.height = request->height();
    r.samples_per_pixel = request->samples_per_pixel();
    r.max_depth = request->max_depth();
    if (request->has_seed()) {
      r.seed = request->seed();
    }
    r.output_dir = request->output_dir();
    r.name = request->name();
    switch (request->filter()) {
      case v1::PIXEL_FILTER_UNSPECIFIED:
        break;
      case v1::PIXEL_FILTER_BOX:
        r.filter = renderer::PixelFilter::kBox;
        break;
      case v1::PIXEL_FILTER_GAUSSIAN:
        r.filter = renderer::PixelFilter::kGaussian;
        break;
      default:
        return absl::InvalidArgumentError("unknown pixel filter");
    }
    if (request->has_region()) {
      const v1::Region& g = request->region();
      r.region = renderer::TileRect{g.x0(), g.y0(), g.x1(), g.y1()};
    }
    switch (request->subdivision()) {
      case v1::SUBDIVISION_FIXED:
        r.subdivision = renderer::Subdivision::kFixed;
        break;
      case v1::SUBDIVISION_UNSPECIFIED:  // the default
      case v1::SUBDIVISION_QUAD_TREE:
        r.subdivision = renderer::Subdivision::kQuadTree;
        break;
      case v1::SUBDIVISION_KD_TREE:
        r.subdivision = renderer::Subdivision::kKdTree;
        break;
      case v1::SUBDIVISION_SORTED_PIXELS:
        r.subdivision = renderer::Subdivision::kSortedPixels;
        break;
      default:
        return absl::InvalidArgumentError("unknown subdivision");
    }
    r.priority = request->priority();
    r.deadline = request->deadline();
    if (request->memory_limit_mb() < 0 || request->memory_limit_mb() > (int64_t{1} << 40)) {
      return absl::InvalidArgumentError(
          absl::StrCat("memory_limit_mb must be in [0, 2^40], got ", request->memory_limit_mb()));
    }
    r.memory_limit_bytes = request->memory_limit_mb() << 20;
    r.bundle_id = request->bundle_id();
    r.technique = request->technique();
    for (const v1::TechniqueOverride& o : request->technique_overrides()) {
      r.technique_overrides.emplace_back(o.object(), o.technique());
    }
    r.allow_idle_tests = request->allow_idle_tests();
    r.max_error = request->max_error();
    if (request->has_noise_threshold()) {
      r.noise_threshold = request->noise_threshold();
    }
    r.min_spp = request->min_spp();
    absl::StatusOr<JobSnapshot> snap =
        jobs_.Submit(r, [context] { return context->IsCancelled(); });
    if (!snap.ok()) {
      ServerLog()->warn("SubmitJob rejected {}: {}", r.scene_path, snap.status().ToString());
    }
    return Reply(snap, response->mutable_job());
  });
}

grpc::Status RenderNodeService::WatchJob(grpc::ServerContext* context,
                                         const v1::WatchJobRequest* request,
                                         grpc::ServerWriter<v1::JobEvent>* writer) {
  return Guard(auth_, metrics_, context, "WatchJob", [&]() -> absl::Status {
    std::optional<JobSnapshot> previous;
    return jobs_.Watch(
        request->job_id(),
        [&](const JobSnapshot& snap) {
          std::vector<v1::JobEvent> events;
          if (!previous) {
            events.emplace_back().set_kind(v1::JobEvent::KIND_SNAPSHOT);
          } else {
            events = Diff(*previous, snap);
          }
          previous = snap;
          for (v1::JobEvent& e : events) {
            FillProgress(snap, &e);
            if (!writer->Write(e)) {
              return false;  // the client went away
            }
          }
          return true;
        },
        [&] { return context->IsCancelled(); });
  });
}

grpc::Status RenderNodeService::GetJob(grpc::ServerContext* context,
                                       const v1::GetJobRequest* request,
                                       v1::Job* response) {
  return Guard(auth_, metrics_, context, "GetJob",
               [&] { return Reply(jobs_.Get(request->job_id()), response); });
}

grpc::Status RenderNodeService::ListJobs(grpc::ServerContext* context,
                                         const v1::ListJobsRequest* request,
                                         v1::ListJobsResponse* response) {
  return Guard(auth_, metrics_, context, "ListJobs", [&]() -> absl::Status {
    if (request->page_size() < 0) {
      return absl::InvalidArgumentError("page_size must not be negative");
    }
    // Pages are bounded by rows and by bytes: a reply never nears gRPC's message limit,
    // whatever the jobs' names and paths hold.
    constexpr int kMaxPageSize = 1000;
    constexpr size_t kMaxPageBytes = 1 << 20;
    const int limit =
        request->page_size() == 0 ? 100 : std::min(request->page_size(), kMaxPageSize);
    std::string last_id;
    int listed = 0;
    bool more = false;
    RN_RETURN_IF_ERROR(jobs_.ListJobs(
        FromProto(request->state()), request->page_token(), limit + 1,
        [&](const JobSnapshot& snap) {
          if (listed == limit) {
            more = true;
            return false;
          }
          v1::Job job;
          ToProto(snap, &job);
          if (listed > 0 && response->ByteSizeLong() + job.ByteSizeLong() > kMaxPageBytes) {
            more = true;
            return false;
          }
          *response->add_jobs() = std::move(job);
          last_id = snap.job.id;
          ++listed;
          return true;
        }));
    if (more) {
      response->set_next_page_token(last_id);
    }
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::CancelJob(grpc::ServerContext* context,
                                          const v1::CancelJobRequest* request,
                                          v1::Job* response) {
  return Guard(auth_, metrics_, context, "CancelJob",
               [&] { return Reply(jobs_.Cancel(request->job_id()), response); });
}

grpc::Status RenderNodeService::GetNodeStatus(grpc::ServerContext* context,
                                              const v1::GetNodeStatusRequest* request,
                                              v1::NodeStatus* response) {
  return Guard(auth_, metrics_, context, "GetNodeStatus", [&]() -> absl::Status {
    response->set_hostname(HostName());
    response->set_version(RENDERNODE_VERSION);
    response->set_cores(HardwareCores());
    response->set_memory_total_bytes(MemoryTotalBytes());
    response->set_memory_available_bytes(MemoryAvailableBytes());
    const NodeSnapshot node = jobs_.Status();
    response->set_queue_length(node.queue_length);
    response->set_running_job_id(node.running_job_id);
    response->set_running_frame(node.running_frame);
    response->set_uptime_seconds(node.uptime_seconds);
    response->set_draining(node.draining);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::EstimateFrame(grpc::ServerContext* context,
                                              const v1::EstimateFrameRequest* request,
                                              v1::FrameEstimate* response) {
  return Guard(auth_, metrics_, context, "EstimateFrame", [&]() -> absl::Status {
    if (request->width() < 0 || request->height() < 0 || request->samples_per_pixel() < 0) {
      return absl::InvalidArgumentError("width, height and samples_per_pixel must not be negative");
    }
    JobRequest r;
    r.scene_path = request->scene_path();
    r.width = request->width();
    r.height = request->height();
    r.samples_per_pixel = request->samples_per_pixel();
    if (request->frame() != 0) {
      r.frame_start = r.frame_end = request->frame();
    }
    r.technique = request->technique();
    for (const v1::TechniqueOverride& o : request->technique_overrides()) {
      r.technique_overrides.emplace_back(o.object(), o.technique());
    }
    absl::StatusOr<FrameEstimate> e = jobs_.Estimate(r, request->frame(), request->split());
    if (!e.ok()) {
      return e.status();
    }
    response->set_predicted_seconds(e->predicted_seconds);
    response->set_mean_pixel_seconds(e->mean_pixel_seconds);
    response->set_max_pixel_seconds(e->max_pixel_seconds);
    response->set_p99_pixel_seconds(e->p99_pixel_seconds);
    response->set_source(e->source);
    response->set_valid_fraction(e->valid_fraction);
    for (const auto& [rect, seconds] : e->regions) {
      v1::PredictedRegion* out = response->add_regions();
      out->mutable_region()->set_x0(rect.x0);
      out->mutable_region()->set_y0(rect.y0);
      out->mutable_region()->set_x1(rect.x1);
      out->mutable_region()->set_y1(rect.y1);
      out->set_predicted_seconds(seconds);
    }
    for (const FrameEstimate::Technique& t : e->techniques) {
      v1::TechniqueEstimate* out = response->add_techniques();
      out->set_technique(t.name);
      out->set_pixels(t.pixels);
      out->set_predicted_seconds(t.predicted_seconds);
      out->set_measured_seconds(t.measured_seconds);
    }
    for (const FrameEstimate::AutoChoice& c : e->auto_choices) {
      v1::ObjectTechnique* out = response->add_auto_choices();
      out->set_object(c.object);
      out->set_technique(c.technique);
      out->set_reason(c.reason);
    }
    return absl::OkStatus();
  });
}

namespace {

void ToProto(const db::CostConstantsRecord& c, v1::CostConstants* out) {
  out->set_t_t(c.t_t);
  out->set_t_a(c.t_a);
  out->set_k_geo(c.k_geo);
  out->set_k_mat(c.k_mat);
  out->set_t_sample(c.t_sample);
  out->set_source(c.source);
  out->set_job_id(c.job_id);
  out->set_frame(c.frame);
  out->set_updated_at(c.updated_at);
}

}  // namespace

grpc::Status RenderNodeService::StreamLog(grpc::ServerContext* context,
                                          const v1::StreamLogRequest* request,
                                          grpc::ServerWriter<v1::LogLine>* writer) {
  return Guard(auth_, metrics_, context, "StreamLog", [&]() -> absl::Status {
    absl::StatusOr<JobSnapshot> snap = jobs_.Get(request->job_id());
    if (!snap.ok()) {
      return snap.status();
    }
    std::ifstream in;
    std::string partial;
    for (;;) {
      if (!in.is_open()) {
        in.open(JobLogPath(log_dir_, request->job_id()), std::ios::binary);
      }
      bool ended = false;
      if (request->follow()) {
        absl::StatusOr<JobSnapshot> now = jobs_.Get(request->job_id());
        ended = !now.ok() || db::IsTerminal(now->job.state);
      }
      std::string chunk;
      if (in.is_open()) {
        in.clear();
        char buf[4096];
        while (in.read(buf, sizeof(buf)) || in.gcount() > 0) {
          chunk.append(buf, static_cast<size_t>(in.gcount()));
        }
      }
      partial += chunk;
      size_t start = 0;
      for (size_t nl = partial.find('\n'); nl != std::string::npos;
           nl = partial.find('\n', start)) {
        v1::LogLine line;
        line.set_text(partial.substr(start, nl - start));
        if (!writer->Write(line)) {
          return absl::CancelledError("the client went away");
        }
        start = nl + 1;
      }
      partial.erase(0, start);
      if (!request->follow() || ended) {
        return absl::OkStatus();
      }
      if (context->IsCancelled()) {
        return absl::CancelledError("the client went away");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(200));  // tail the file
    }
  });
}

grpc::Status RenderNodeService::FetchOutput(grpc::ServerContext* context,
                                            const v1::FetchOutputRequest* request,
                                            grpc::ServerWriter<v1::OutputChunk>* writer) {
  return Guard(auth_, metrics_, context, "FetchOutput", [&]() -> absl::Status {
    absl::StatusOr<JobSnapshot> snap = jobs_.Get(request->job_id());
    if (!snap.ok()) {
      return snap.status();
    }
    const auto frame =
        std::find_if(snap->frames.begin(), snap->frames.end(),
                     [&](const db::FrameRecord& f) { return f.frame == request->frame(); });
    if (frame == snap->frames.end()) {
      return absl::NotFoundError("job " + request->job_id() + " has no frame " +
                                 std::to_string(request->frame()));
    }
    if (frame->state != db::FrameState::kDone) {
      return absl::FailedPreconditionError("frame " + std::to_string(frame->frame) + " is " +
                                           std::string(db::ToString(frame->state)));
    }
    std::string path;
    switch (request->kind()) {
      case v1::OUTPUT_KIND_UNSPECIFIED:
      case v1::OUTPUT_KIND_BEAUTY_EXR:
        path = frame->beauty_exr;
        break;
      case v1::OUTPUT_KIND_BEAUTY_PNG:
        path = frame->beauty_png;
        break;
      case v1::OUTPUT_KIND_AOVS:
        path = frame->aov_exr;
        break;
      case v1::OUTPUT_KIND_PERFORMANCE:
        path = frame->pi_exr;
        break;
      default:
        return absl::InvalidArgumentError("unknown output kind");
    }
    // Only the file the node wrote, never what a symlink planted in its place points to.
    absl::StatusOr<UniqueFd> fd = OpenWrittenOutput(path);
    if (!fd.ok()) {
      return fd.status();
    }
    struct stat st {};
    if (::fstat(fd->get(), &st) != 0) {
      return absl::DataLossError("output file " + path + " is missing");
    }
    const int64_t size = st.st_size;
    constexpr size_t kChunk = 1 << 20;
    std::string buffer(kChunk, '\0');
    int64_t offset = 0;
    bool first = true;
    while (first || offset < size) {
      const ssize_t got = ::read(fd->get(), buffer.data(), kChunk);
      if (got < 0 || (got == 0 && !first)) {
        return absl::DataLossError("output file " + path + " shrank while being sent");
      }
      v1::OutputChunk chunk;
      if (first) {
        chunk.set_file_name(std::filesystem::path(path).filename().string());
        chunk.set_total_size(size);
      }
      chunk.set_offset(offset);
      chunk.set_data(buffer.data(), static_cast<size_t>(got));
      if (!writer->Write(chunk)) {
        return absl::CancelledError("the client went away");
      }
      offset += got;
      first = false;
      if (got == 0) {
        break;
      }
    }
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::GetCostConstants(grpc::ServerContext* context,
                                                 const v1::GetCostConstantsRequest* request,
                                                 v1::CostConstants* response) {
  return Guard(auth_, metrics_, context, "GetCostConstants", [&]() -> absl::Status {
    absl::StatusOr<db::CostConstantsRecord> c = jobs_.GetCostConstants(request->scene_path());
    if (!c.ok()) {
      return c.status();
    }
    ToProto(*c, response);
    absl::StatusOr<std::vector<db::CostConstantsRecord>> history =
        jobs_.CostConstantsHistory(c->scene_hash, 20);
    if (history.ok()) {
      for (const db::CostConstantsRecord& h : *history) {
        ToProto(h, response->add_history());
      }
    }
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::SetCostConstants(grpc::ServerContext* context,
                                                 const v1::SetCostConstantsRequest* request,
                                                 v1::CostConstants* response) {
  return Guard(auth_, metrics_, context, "SetCostConstants", [&]() -> absl::Status {
    const v1::CostConstants& in = request->constants();
    db::CostConstantsRecord c;
    c.t_t = in.t_t();
    c.t_a = in.t_a();
    c.k_geo = in.k_geo();
    c.k_mat = in.k_mat();
    c.t_sample = in.t_sample();
    if (absl::Status s = jobs_.SetCostConstants(request->scene_path(), c); !s.ok()) {
      return s;
    }
    absl::StatusOr<db::CostConstantsRecord> now = jobs_.GetCostConstants(request->scene_path());
    if (!now.ok()) {
      return now.status();
    }
    ToProto(*now, response);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::GetPerformanceImage(grpc::ServerContext* context,
                                                    const v1::GetPerformanceImageRequest* request,
                                                    v1::PerformanceImage* response) {
  return Guard(auth_, metrics_, context, "GetPerformanceImage", [&]() -> absl::Status {
    absl::StatusOr<FramePerformance> pi = jobs_.GetPerformance(request->job_id(), request->frame());
    if (!pi.ok()) {
      return pi.status();
    }
    response->set_job_id(request->job_id());
    response->set_frame(request->frame());
    response->set_width(pi->width);
    response->set_height(pi->height);
    response->set_path(pi->pi_exr);
    for (const db::PerformanceSummary& c : pi->channels) {
      v1::PerformanceChannel* channel = response->add_channels();
      channel->set_name(c.channel);
      channel->set_sum(c.sum);
      channel->set_mean(c.mean);
      channel->set_min(c.min);
      channel->set_max(c.max);
      channel->set_p50(c.p50);
      channel->set_p99(c.p99);
    }
    if (request->include_exr()) {
      absl::StatusOr<UniqueFd> fd = OpenWrittenOutput(pi->pi_exr);
      if (!fd.ok()) {
        return fd.status();
      }
      struct stat st {};
      if (::fstat(fd->get(), &st) != 0) {
        return absl::DataLossError("performance image " + pi->pi_exr + " is missing");
      }
      const auto size = static_cast<size_t>(st.st_size);
      if (static_cast<int64_t>(size) > kMaxInlineExrBytes) {
        return absl::ResourceExhaustedError("performance image " + pi->pi_exr + " is " +
                                            std::to_string(size) + " bytes, over the reply limit");
      }
      std::string bytes(size, '\0');
      if (::pread(fd->get(), bytes.data(), size, 0) != static_cast<ssize_t>(size)) {
        return absl::DataLossError("cannot read performance image " + pi->pi_exr);
      }
      response->set_exr(std::move(bytes));
    }
    return absl::OkStatus();
  });
}

namespace {

void FillReport(JobManager& jobs, v1::NodeReport* out) {
  const NodeSnapshot node = jobs.Status();
  out->set_hostname(HostName());
  out->set_version(RENDERNODE_VERSION);
  out->set_uptime_seconds(node.uptime_seconds);
  switch (node.state) {
    case NodeState::kUp:
      out->set_state(v1::NODE_STATE_UP);
      break;
    case NodeState::kDraining:
      out->set_state(v1::NODE_STATE_DRAINING);
      break;
    case NodeState::kDrained:
      out->set_state(v1::NODE_STATE_DRAINED);
      break;
  }
  out->set_cores_total(node.cores_total);
  out->set_cores_locked(node.cores_locked);
  out->set_cores_in_use(node.cores_in_use);
  out->set_hardware_threads(HardwareCores());
  out->set_memory_total_bytes(MemoryTotalBytes());
  out->set_memory_available_bytes(MemoryAvailableBytes());
  const std::array<double, 3> load = LoadAverages();
  out->set_load_1m(load[0]);
  out->set_load_5m(load[1]);
  out->set_load_15m(load[2]);
  out->set_queue_length(node.queue_length);
  out->set_running_job_id(node.running_job_id);
  out->set_running_frame(node.running_frame);
  if (!node.running_job_id.empty()) {
    if (absl::StatusOr<JobSnapshot> snap = jobs.Get(node.running_job_id); snap.ok() && snap->live) {
      const LiveFrame& live = *snap->live;
      out->set_running_frame_progress(live.samples_total > 0
                                          ? static_cast<double>(live.samples_done) /
                                                static_cast<double>(live.samples_total)
                                          : 0);
    }
  }
  out->set_daemon_rss_bytes(ProcessRssBytes());
  out->set_running_frame_estimate_bytes(node.running_frame_estimate_bytes);
  out->set_frame_memory_limit_bytes(node.frame_memory_limit_bytes);
}

}  // namespace

grpc::Status RenderNodeService::UploadScene(grpc::ServerContext* context,
                                            grpc::ServerReader<v1::SceneChunk>* reader,
                                            v1::SceneBundle* response) {
  return Guard(auth_, metrics_, context, "UploadScene", [&]() -> absl::Status {
    v1::SceneChunk chunk;
    absl::StatusOr<BundleInfo> bundle =
        jobs_.UploadBundle([&](std::string* bytes) -> absl::StatusOr<bool> {
          if (context->IsCancelled()) {
            return absl::CancelledError("the client went away during the upload");
          }
          if (!reader->Read(&chunk)) {
            return false;
          }
          bytes->swap(*chunk.mutable_data());
          return true;
        });
    if (!bundle.ok()) {
      ServerLog()->warn("UploadScene from {} rejected: {}", context->peer(),
                        bundle.status().ToString());
      return bundle.status();
    }
    response->set_bundle_id(bundle->id);
    response->set_scene_path(bundle->scene_path);
    response->set_archive_bytes(bundle->archive_bytes);
    response->set_files(bundle->files);
    response->set_already_present(bundle->already_present);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::GetNodeReport(grpc::ServerContext* context,
                                              const v1::GetNodeReportRequest* request,
                                              v1::NodeReport* response) {
  return Guard(auth_, metrics_, context, "GetNodeReport", [&]() -> absl::Status {
    FillReport(jobs_, response);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::DrainNode(grpc::ServerContext* context,
                                          const v1::DrainNodeRequest* request,
                                          v1::NodeReport* response) {
  return Guard(auth_, metrics_, context, "DrainNode", [&]() -> absl::Status {
    switch (request->mode()) {
      case v1::DrainNodeRequest::MODE_LAZY:
        jobs_.Drain(DrainMode::kLazy);
        break;
      case v1::DrainNodeRequest::MODE_IMMEDIATE:
        jobs_.Drain(DrainMode::kImmediate);
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("mode must be MODE_LAZY or MODE_IMMEDIATE, got ", request->mode()));
    }
    FillReport(jobs_, response);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::ResumeNode(grpc::ServerContext* context,
                                           const v1::ResumeNodeRequest* request,
                                           v1::NodeReport* response) {
  return Guard(auth_, metrics_, context, "ResumeNode", [&]() -> absl::Status {
    jobs_.Resume();
    FillReport(jobs_, response);
    return absl::OkStatus();
  });
}

namespace {

// The count a Lock/UnlockCoresRequest asks for: -1 for all, else a positive number.
template <typename Request>
absl::StatusOr<int> RequestedCores(const Request& request) {
  if (request.all()) {
    return -1;
  }
  if (request.cores() <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("cores must be positive (or set all), got ", request.cores()));
  }
  return request.cores();
}

}  // namespace

grpc::Status RenderNodeService::LockCores(grpc::ServerContext* context,
                                          const v1::LockCoresRequest* request,
                                          v1::NodeReport* response) {
  return Guard(auth_, metrics_, context, "LockCores", [&]() -> absl::Status {
    RN_ASSIGN_OR_RETURN(const int cores, RequestedCores(*request));
    RN_RETURN_IF_ERROR(jobs_.LockCores(cores).status());
    FillReport(jobs_, response);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::UnlockCores(grpc::ServerContext* context,
                                            const v1::UnlockCoresRequest* request,
                                            v1::NodeReport* response) {
  return Guard(auth_, metrics_, context, "UnlockCores", [&]() -> absl::Status {
    RN_ASSIGN_OR_RETURN(const int cores, RequestedCores(*request));
    RN_RETURN_IF_ERROR(jobs_.UnlockCores(cores).status());
    FillReport(jobs_, response);
    return absl::OkStatus();
  });
}

}  // namespace rendernode::server
