#include "client/cli.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <tuple>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <google/protobuf/util/json_util.h>

namespace rendernode::client {
namespace {

double MonotonicSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "invalid argument";
    case grpc::StatusCode::NOT_FOUND:
      return "not found";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "beyond the node's limits";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "failed precondition";
    case grpc::StatusCode::UNAVAILABLE:
      return "unavailable";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "deadline exceeded";
    case grpc::StatusCode::CANCELLED:
      return "cancelled";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "permission denied";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "unauthenticated";
    default:
      return absl::StrFormat("status %d", static_cast<int>(code));
  }
}

}  // namespace

std::string ToJson(const google::protobuf::Message& message) {
  std::string json;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  (void)google::protobuf::util::MessageToJsonString(message, &json, options);
  return json;
}

bool LoadTlsFiles(GlobalOptions* options) {
  if (options->cert_file.empty() != options->key_file.empty()) {
    std::fprintf(stderr, "error: --cert and --key go together\n");
    return false;
  }
  for (auto [file, pem, flag] : {std::tuple{&options->ca_file, &options->ca_pem, "--ca"},
                                 std::tuple{&options->cert_file, &options->cert_pem, "--cert"},
                                 std::tuple{&options->key_file, &options->key_pem, "--key"}}) {
    if (file->empty()) {
      continue;
    }
    std::ifstream in(*file, std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    if (!in || text.str().find("-----BEGIN") == std::string::npos) {
      std::fprintf(stderr, "error: %s: %s is missing or not a PEM file\n", flag, file->c_str());
      return false;
    }
    *pem = text.str();
    options->tls = true;
  }
  return true;
}

std::unique_ptr<v1::RenderNode::Stub> Connect(const GlobalOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(80 << 20);  // performance images come inline
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (options.tls) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.ca_pem;  // empty: the system's roots
    ssl.pem_cert_chain = options.cert_pem;
    ssl.pem_private_key = options.key_pem;
    credentials = grpc::SslCredentials(ssl);
  }
  return v1::RenderNode::NewStub(grpc::CreateCustomChannel(options.node, credentials, args));
}

void Authorize(grpc::ClientContext* context, const GlobalOptions& options) {
  if (!options.token.empty()) {
    context->AddMetadata("authorization", "Bearer " + options.token);
  }
}

int ReportRpcError(const std::string& what,
                   const grpc::Status& status,
                   const GlobalOptions& options) {
  const bool unreachable = status.error_code() == grpc::StatusCode::UNAVAILABLE &&
                           status.error_message().find("draining") == std::string::npos;
  if (unreachable) {
    std::cerr << "error: cannot reach rendernoded at " << options.node << " (" << what
              << "): " << status.error_message()
              << "\n       start it with `rendernoded`, or pass --node HOST:PORT\n";
    return kExitUnavailable;
  }
  if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    std::cerr << "error: " << what << ": no answer from " << options.node << "\n";
    return kExitUnavailable;
  }
  std::cerr << "error: " << what << ": " << CodeName(status.error_code()) << ": "
            << status.error_message() << "\n";
  return kExitUsage;
}

ProgressBar::ProgressBar() : tty_(isatty(STDERR_FILENO) != 0) {}

void ProgressBar::Update(double fraction, const std::string& label) {
  fraction = std::clamp(fraction, 0.0, 1.0);
  const double now = MonotonicSeconds();
  if (!tty_ && last_print_ >= 0 && now - last_print_ < 5 && fraction < 1) {
    return;
  }
  if (tty_ && last_print_ >= 0 && now - last_print_ < 0.1 && fraction < 1) {
    return;
  }
  last_print_ = now;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(std::lround(fraction * kWidth));
  const std::string bar = std::string(filled, '#') + std::string(kWidth - filled, '.');
  const std::string line = absl::StrFormat("[%s] %5.1f%%  %s", bar, fraction * 100, label);
  if (line == last_line_ && drawn_) {
    return;
  }
  last_line_ = line;
  if (tty_) {
    std::fprintf(stderr, "\r%-100s", line.c_str());
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
  drawn_ = true;
}

void ProgressBar::Clear() {
  if (tty_ && drawn_) {
    std::fprintf(stderr, "\r%-100s\r", "");
    std::fflush(stderr);
  }
  drawn_ = false;
  last_print_ = -1;
  last_line_.clear();
}

void ProgressBar::Finish() {
  if (tty_ && drawn_) {
    std::fprintf(stderr, "\n");
  }
  drawn_ = false;
}

std::string FormatDuration(double seconds) {
  if (seconds < 0) {
    return "?";
  }
  const auto s = static_cast<long long>(std::llround(seconds));
  if (s < 60) {
    return absl::StrFormat("%llds", s);
  }
  if (s < 3600) {
    return absl::StrFormat("%lldm%02llds", s / 60, s % 60);
  }
  return absl::StrFormat("%lldh%02lldm", s / 3600, (s % 3600) / 60);
}

std::string JobStateName(v1::JobState state) {
  switch (state) {
    case v1::JOB_STATE_QUEUED:
      return "queued";
    case v1::JOB_STATE_RUNNING:
      return "running";
    case v1::JOB_STATE_SUCCEEDED:
      return "succeeded";
    case v1::JOB_STATE_FAILED:
      return "failed";
    case v1::JOB_STATE_CANCELLED:
      return "cancelled";
    default:
      return "unknown";
  }
}

std::string FrameStateName(v1::FrameState state) {
  switch (state) {
    case v1::FRAME_STATE_PENDING:
      return "pending";
    case v1::FRAME_STATE_RUNNING:
      return "running";
    case v1::FRAME_STATE_DONE:
      return "done";
    case v1::FRAME_STATE_FAILED:
      return "failed";
    case v1::FRAME_STATE_CANCELLED:
      return "cancelled";
    default:
      return "unknown";
  }
}

void PrintFrameStats(const v1::Frame& f) {
  const double mrays = f.render_seconds() > 0 ? f.rays() / f.render_seconds() / 1e6 : 0;
  std::printf("  frame %d: %s", f.frame(), FrameStateName(f.state()).c_str());
  if (f.state() == v1::FRAME_STATE_DONE) {
    std::printf(" in %.2f s, %lld samples, %lld rays (%.2f Mrays/s), mean RGB %.4f %.4f %.4f\n",
                f.render_seconds(), static_cast<long long>(f.samples()),
                static_cast<long long>(f.rays()), mrays, f.mean_r(), f.mean_g(), f.mean_b());
    std::printf("    beauty %s\n    png    %s\n    aovs   %s\n    pi     %s\n",
                f.beauty_exr().c_str(), f.beauty_png().c_str(), f.aov_exr().c_str(),
                f.performance_exr().c_str());
    if (f.techniques_size() > 1) {
      for (const v1::FrameTechnique& t : f.techniques()) {
        std::printf("    technique %-24s %8lld pixels  %.3f s\n", t.technique().c_str(),
                    static_cast<long long>(t.pixels()), t.seconds());
      }
    }
    for (const v1::AppliedDecision& d : f.decisions()) {
      std::printf("    decision  %s %s: %s -> %s (error %.4f, saves %.0f%%)\n", d.kind().c_str(),
                  d.target().c_str(), d.from_choice().c_str(), d.to_choice().c_str(), d.error(),
                  100 * d.saved_fraction());
    }
    if (!f.deadline_note().empty()) {
      std::printf("    %s\n", f.deadline_note().c_str());
    }
    std::fflush(stdout);  // keep the order with the progress bar on stderr
  } else if (!f.error().empty()) {
    std::printf(": %s\n", f.error().c_str());
  } else {
    std::printf("\n");
  }
}

void PrintJob(const v1::Job& job, bool verbose) {
  const v1::JobSettings& s = job.settings();
  std::printf("job %s  %s  %s\n", job.id().c_str(), JobStateName(job.state()).c_str(),
              s.name().c_str());
  std::printf("  scene %s\n  frames %d-%d  %dx%d  %d spp  max depth %d  seed %llu\n",
              s.scene_path().c_str(), s.frame_start(), s.frame_end(), s.width(), s.height(),
              s.samples_per_pixel(), s.max_depth(), static_cast<unsigned long long>(s.seed()));
  std::printf("  technique %s", s.technique().empty() ? "path" : s.technique().c_str());
  for (const v1::TechniqueOverride& o : s.technique_overrides()) {
    std::printf("  %s=%s", o.object().c_str(), o.technique().c_str());
  }
  std::printf("\n");
  if (s.noise_threshold() > 0) {
    std::printf("  adaptive sampling: noise threshold %.3g, min spp %s\n", s.noise_threshold(),
                s.min_spp() > 0 ? absl::StrCat(s.min_spp()).c_str() : "automatic");
  }
  if (s.deadline() > 0 || s.allow_idle_tests()) {
    std::printf(
        "  %s%s%s\n",
        s.deadline() > 0 ? absl::StrFormat("deadline %.0f", s.deadline()).c_str() : "",
        s.max_error() > 0 ? absl::StrFormat(" (max error %.3g)", s.max_error()).c_str() : "",
        s.allow_idle_tests() ? "  idle tests allowed" : "");
  }
  std::printf("  output %s\n  progress %d/%d frames (%.1f%%)", s.output_dir().c_str(),
              job.frames_done(), job.frames_total(), job.progress() * 100);
  if (job.state() == v1::JOB_STATE_RUNNING && job.eta_seconds() >= 0) {
    std::printf(", ETA %s", FormatDuration(job.eta_seconds()).c_str());
  }
  std::printf("\n");
  if (!job.error().empty()) {
    std::printf("  error: %s\n", job.error().c_str());
  }
  if (verbose) {
    for (const v1::Frame& f : job.frames()) {
      PrintFrameStats(f);
    }
  }
}

int FollowJob(v1::RenderNode::Stub& stub, const std::string& job_id, const GlobalOptions& options) {
  grpc::ClientContext context;
  Authorize(&context, options);
  v1::WatchJobRequest request;
  request.set_job_id(job_id);
  auto reader = stub.WatchJob(&context, request);
  ProgressBar bar;
  v1::JobEvent event;
  v1::Job last;
  while (reader->Read(&event)) {
    last = event.job();
    std::string label;
    if (last.state() != v1::JOB_STATE_RUNNING) {
      label = JobStateName(last.state());
    } else {
      label = event.frame() == 0 ? absl::StrFormat("starting (%d/%d frames done)",
                                                   last.frames_done(), last.frames_total())
                                 : absl::StrFormat("frame %d (%d/%d done)", event.frame(),
                                                   last.frames_done(), last.frames_total());
      if (event.tiles_total() > 0) {
        label += absl::StrFormat("  tiles %d/%d", event.tiles_done(), event.tiles_total());
      }
      if (last.eta_seconds() >= 0) {
        label += "  ETA " + FormatDuration(last.eta_seconds());
      }
    }
    if (event.kind() == v1::JobEvent::KIND_FRAME_DONE && !options.json) {
      bar.Clear();
      for (const v1::Frame& f : last.frames()) {
        if (f.frame() == event.frame()) {
          PrintFrameStats(f);
        }
      }
    }
    bar.Update(last.progress(), label);
  }
  bar.Finish();
  const grpc::Status status = reader->Finish();
  if (!status.ok()) {
    return ReportRpcError("watch " + job_id, status, options);
  }
  if (options.json) {
    std::printf("%s\n", ToJson(last).c_str());
  } else {
    std::printf("job %s %s", job_id.c_str(), JobStateName(last.state()).c_str());
    if (!last.error().empty()) {
      std::printf(": %s", last.error().c_str());
    }
    std::printf("\n");
  }
  return last.state() == v1::JOB_STATE_SUCCEEDED ? kExitOk : kExitJobFailed;
}

std::string NodeStateName(v1::NodeState state) {
  switch (state) {
    case v1::NODE_STATE_UP:
      return "up";
    case v1::NODE_STATE_DRAINING:
      return "draining";
    case v1::NODE_STATE_DRAINED:
      return "drained";
    default:
      return "unknown";
  }
}

void PrintNodeReport(const v1::NodeReport& r, const std::string& address) {
  constexpr double kGiB = 1024.0 * 1024.0 * 1024.0;
  std::printf("node %s (rendernoded %s) at %s: %s, up %s\n", r.hostname().c_str(),
              r.version().c_str(), address.c_str(), NodeStateName(r.state()).c_str(),
              FormatDuration(r.uptime_seconds()).c_str());
  std::printf("  cores   %d total, %d locked, %d in use (%d hardware threads)\n", r.cores_total(),
              r.cores_locked(), r.cores_in_use(), r.hardware_threads());
  std::printf("  memory  %.1f GiB free of %.1f GiB; daemon RSS %.2f GiB; frame limit %.1f GiB\n",
              r.memory_available_bytes() / kGiB, r.memory_total_bytes() / kGiB,
              r.daemon_rss_bytes() / kGiB, r.frame_memory_limit_bytes() / kGiB);
  std::printf("  load    %.2f %.2f %.2f\n", r.load_1m(), r.load_5m(), r.load_15m());
  if (r.running_job_id().empty()) {
    std::printf("  running nothing; %d job(s) queued\n", r.queue_length());
  } else {
    std::printf("  running job %s frame %d (%.0f%%, about %.2f GiB); %d job(s) queued\n",
                r.running_job_id().c_str(), r.running_frame(), 100 * r.running_frame_progress(),
                r.running_frame_estimate_bytes() / kGiB, r.queue_length());
  }
}

}  // namespace rendernode::client
