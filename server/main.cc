// rendernoded: the render-node daemon. Wires configuration, signals and the Daemon together.
#include <pthread.h>
#include <signal.h>

#include <cstdlib>
#include <iostream>
#include <thread>

#include <CLI/CLI.hpp>

#include "server/daemon.h"
#include "server/logging.h"

int main(int argc, char** argv) {
  using rendernode::server::NodeConfig;
  NodeConfig config;
  CLI::App app{"rendernoded: render-farm node daemon (gRPC service rendernode.v1.RenderNode)"};
  app.add_option("--listen", config.listen, "Address to serve on, host:port (port 0 = any)")
      ->capture_default_str();
  app.add_option("--state-dir", config.state_dir,
                 "Directory for the database, outputs and the lock file (default: " +
                     rendernode::server::DefaultStateDir() + ")");
  app.add_option("--threads", config.render_threads, "Render threads (0 = all cores)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  app.add_option("--max-spp", config.limits.max_samples_per_pixel,
                 "Largest samples per pixel a job may ask for")
      ->check(CLI::Range(1, 1 << 30))
      ->capture_default_str();
  app.add_option("--max-width", config.limits.max_width, "Largest image width")
      ->check(CLI::Range(1, 1 << 30))
      ->capture_default_str();
  app.add_option("--max-height", config.limits.max_height, "Largest image height")
      ->check(CLI::Range(1, 1 << 30))
      ->capture_default_str();
  app.add_option("--max-depth", config.limits.max_depth, "Largest path depth")
      ->check(CLI::Range(1, 1 << 30))
      ->capture_default_str();
  app.add_option("--max-frames", config.limits.max_frames_per_job, "Most frames per job")
      ->check(CLI::Range(1, 1 << 30))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  // Signals are taken by one thread with sigwait; every other thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto daemon = rendernode::server::Daemon::Start(config);
  if (!daemon.ok()) {
    rendernode::server::ServerLog()->critical("cannot start: {}", daemon.status().ToString());
    return EXIT_FAILURE;
  }
  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    rendernode::server::ServerLog()->info("received {}, draining",
                                          sig == SIGTERM ? "SIGTERM" : "SIGINT");
    (*daemon)->Shutdown();
  });
  (*daemon)->Wait();
  waiter.join();
  return EXIT_SUCCESS;
}
