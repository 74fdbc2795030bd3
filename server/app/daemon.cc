#include "server/app/daemon.h"

#include <fcntl.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <absl/strings/str_cat.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>
#include <prometheus/metric_family.h>
#include <sys/file.h>

#include "common/status_macros.h"
#include "db/sqlite_job_store.h"
#include "renderer/glraster/gl_raster_device.h"
#include "renderer/io/resource_manager.h"
#include "server/api/auth.h"
#include "server/api/health_service.h"
#include "server/api/metrics.h"
#include "server/api/render_node_service.h"
#include "server/idle/idle_tester.h"
#include "server/jobs/job_manager.h"
#include "server/node/logging.h"

namespace rendernode::server {
namespace fs = std::filesystem;

struct Daemon::Impl {
  NodeConfig config;
  int lock_fd = -1;
  std::unique_ptr<db::SqliteJobStore> store;
  std::unique_ptr<renderer::ResourceManager> resources;
  std::unique_ptr<JobManager> jobs;
  std::unique_ptr<IdleTester> idle;  // after jobs: destroyed before them
  std::unique_ptr<Authenticator> auth;
  RpcMetrics rpc_metrics;
  std::unique_ptr<RenderNodeService> service;
  std::unique_ptr<HealthService> health;
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<MetricsServer> metrics;  // declared after jobs: stopped before them
  int port = 0;
  bool shut_down = false;

  ~Impl() {
    if (lock_fd >= 0) {
      close(lock_fd);
    }
  }
};

namespace {

// An exclusive advisory lock on <state>/rendernoded.lock, held for the daemon's life, so two
// daemons never share one database.
absl::StatusOr<int> LockStateDir(const fs::path& dir) {
  const fs::path path = dir / "rendernoded.lock";
  const int fd = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot open ", path.string(), ": ", strerror(errno)));
  }
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    close(fd);
    return absl::FailedPreconditionError(
        absl::StrCat("state directory ", dir.string(), " is in use by another rendernoded"));
  }
  const std::string pid = std::to_string(getpid()) + "\n";
  if (ftruncate(fd, 0) != 0 || write(fd, pid.data(), pid.size()) < 0) {
    // The pid is informational only.
  }
  return fd;
}

absl::StatusOr<std::string> ReadPem(const std::string& path, const char* key) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("security.", key, ": cannot read ", path));
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().find("-----BEGIN") == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("security.", key, ": ", path, " is not a PEM file"));
  }
  return text.str();
}

// Plaintext, TLS, or mutual TLS (client certificates required and verified).
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentials(
    const NodeConfig& config) {
  if (config.tls_cert.empty()) {
    return grpc::InsecureServerCredentials();
  }
  grpc::SslServerCredentialsOptions options;
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  RN_ASSIGN_OR_RETURN(pair.cert_chain, ReadPem(config.tls_cert, "tls_cert"));
  RN_ASSIGN_OR_RETURN(pair.private_key, ReadPem(config.tls_key, "tls_key"));
  options.pem_key_cert_pairs.push_back(std::move(pair));
  if (!config.tls_client_ca.empty()) {
    RN_ASSIGN_OR_RETURN(options.pem_root_certs, ReadPem(config.tls_client_ca, "tls_client_ca"));
    options.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  } else {
    options.client_certificate_request = GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE;
  }
  return grpc::SslServerCredentials(options);
}

}  // namespace

Daemon::Daemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Daemon::~Daemon() {
  Shutdown();
  Wait();
}

absl::StatusOr<std::unique_ptr<Daemon>> Daemon::Start(const NodeConfig& config) {
  const bool mutual_tls = !config.tls_client_ca.empty();
  if (!IsLoopbackListen(config.listen) && config.auth_tokens.empty() && !mutual_tls) {
    return absl::FailedPreconditionError(
        "listening on " + config.listen +
        " (beyond loopback) requires [security] tokens or mutual TLS (tls_client_ca) in the "
        "configuration file");
  }
  if (!IsLoopbackListen(config.listen) && !config.auth_tokens.empty() && config.tls_cert.empty()) {
    ServerLog()->warn("tokens are sent in clear text beyond loopback; set [security] tls_cert");
  }
  RN_ASSIGN_OR_RETURN(const std::shared_ptr<grpc::ServerCredentials> credentials,
                      ServerCredentials(config));
  if (!IsLoopbackListen(config.listen) && config.roots.empty()) {
    ServerLog()->warn(
        "listening beyond loopback without [paths] roots: jobs may name any file this user can "
        "read or write");
  }
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  if (impl->config.state_dir.empty()) {
    impl->config.state_dir = DefaultStateDir();
  }
  std::error_code ec;
  const fs::path state = fs::absolute(impl->config.state_dir, ec);
  impl->config.state_dir = state.string();
  fs::create_directories(state / "outputs", ec);
  if (ec) {
    return absl::UnavailableError(
        absl::StrCat("cannot create state directory ", state.string(), ": ", ec.message()));
  }
  RN_ASSIGN_OR_RETURN(impl->lock_fd, LockStateDir(state));
  RN_ASSIGN_OR_RETURN(impl->store, db::SqliteJobStore::Open((state / "rendernode.db").string()));
  // Converted textures and compiled shaders; safe to delete when the daemon is stopped.
  impl->resources = std::make_unique<renderer::ResourceManager>((state / "cache").string());
  impl->jobs = std::make_unique<JobManager>(*impl->store, *impl->resources, impl->config);
  impl->idle = std::make_unique<IdleTester>(*impl->store, *impl->jobs, impl->config,
                                            renderer::MakeGlRasterDevice);
  impl->jobs->SetWorkArrived([idle = impl->idle.get()] { idle->Preempt(); });
  impl->auth = std::make_unique<Authenticator>(impl->config.auth_tokens);
  AttachJobLogFiles((state / "logs").string(), 8u << 20);  // 8 MiB per job
  impl->service = std::make_unique<RenderNodeService>(*impl->jobs, *impl->idle, *impl->auth,
                                                      (state / "logs").string(), impl->rpc_metrics);

  impl->health = std::make_unique<HealthService>(
      [jobs = impl->jobs.get()] { return !jobs->Status().draining; });
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // gRPC binds with SO_REUSEPORT by default: a second daemon on the same port would share it
  // (and its requests) silently. Without it the second one fails to start.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddListeningPort(impl->config.listen, credentials, &impl->port);
  builder.RegisterService(impl->service.get());
  builder.RegisterService(impl->health.get());
  builder.SetMaxSendMessageSize(
      static_cast<int>(RenderNodeService::kMaxInlineExrBytes + (1 << 20)));
  impl->server = builder.BuildAndStart();
  if (impl->server == nullptr || impl->port == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", impl->config.listen,
                                               " (is another daemon using the port?)"));
  }
  RN_RETURN_IF_ERROR(impl->jobs->Start());
  impl->idle->Start();
  if (!impl->config.metrics_listen.empty()) {
    Impl* raw = impl.get();
    RN_ASSIGN_OR_RETURN(impl->metrics, MetricsServer::Start(impl->config.metrics_listen, [raw] {
                          return CollectMetrics(*raw->jobs, raw->rpc_metrics, raw->idle.get());
                        }));
    if (!IsLoopbackListen(impl->config.metrics_listen)) {
      ServerLog()->warn("the metrics endpoint {} is unauthenticated and beyond loopback",
                        impl->config.metrics_listen);
    }
    ServerLog()->info("metrics served on port {} (GET /metrics)", impl->metrics->port());
  }
  {
    // Where tools and tests find the port when it was chosen by the kernel.
    std::ofstream(state / "rendernoded.port") << impl->port << "\n";
  }
  ServerLog()->info("rendernoded listening on port {} ({}; state {})", impl->port,
                    config.tls_cert.empty() ? "plaintext"
                    : mutual_tls            ? "mutual TLS"
                                            : "TLS",
                    state.string());
  return std::unique_ptr<Daemon>(new Daemon(std::move(impl)));
}

int Daemon::port() const {
  return impl_->port;
}

void Daemon::Shutdown() {
  if (impl_->shut_down) {
    return;
  }
  impl_->shut_down = true;
  ServerLog()->info("shutting down: the running frame stops at its next sample pass");
  impl_->health->Shutdown();  // probes see NOT_SERVING from here on
  impl_->metrics.reset();
  impl_->idle->Shutdown();
  impl_->jobs->Shutdown();
  // Give streams a moment to see the final state, then stop.
  impl_->server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  ServerLog()->info("stopped");
}

void Daemon::Wait() {
  impl_->server->Wait();
}

}  // namespace rendernode::server
