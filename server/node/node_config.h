// Settings of one rendernoded process, with defaults (plain structs, no globals).
#ifndef RENDERNODE_SERVER_NODE_NODE_CONFIG_H_
#define RENDERNODE_SERVER_NODE_NODE_CONFIG_H_

#include <string>
#include <vector>

namespace rendernode::server {

inline constexpr int kDefaultPort = 50651;
inline constexpr const char* kDefaultListen = "127.0.0.1:50651";

// What a single job may ask for. Requests beyond these get RESOURCE_EXHAUSTED.
struct Limits {
  int max_width = 16384;
  int max_height = 16384;
  long long max_pixels = 8192LL * 8192LL;  // about 3.5 GB of frame buffers
  int max_samples_per_pixel = 65536;
  int max_depth = 1024;
  int max_frames_per_job = 10000;
  int max_queue_length = 1000;  // queued jobs (not counting the running one)
  // Memory one frame may use (frame buffers, scene, textures), MiB. 0: 90% of physical memory.
  // A job may ask for less; a frame that would need more fails with RESOURCE_EXHAUSTED.
  long long max_job_memory_mb = 0;
  long long max_bundle_mb = 1024;  // uploaded scene archives (unpacked: 4x this, 100x the archive)
  long long max_bundles_total_mb = 32768;  // all stored bundles; LRU ones no job needs go
  // A frame that was running when the daemon died more often than this fails with its job
  // instead of running again (the crash-loop breaker).
  int max_frame_crashes = 2;
};

// Progressive rendering: frames render in passes of samples and are checkpointed to
// <state_dir>/checkpoints so that a drain, restart or crash loses at most one interval.
struct CheckpointConfig {
  int samples_per_pass = 16;  // the first pass, and the least a pass takes
  // Later passes grow until one takes about this long (0: all of samples_per_pass). A drain
  // with --immediate, or locked cores, take effect at the next pass: within about this long.
  double pass_seconds = 2;
  int interval_seconds = 60;  // 0: checkpoint only when draining or shutting down
};

// Idle-time trials (server/idle): off unless enabled here or by SetIdlePolicy, and then only on
// scenes their submitters allow.
struct IdleConfig {
  bool enabled = false;
  int threads = 0;              // trial threads; 0: the node's render cores
  double tau = 0.05;            // the rel_rmse a cheaper choice may add (or a sample count reach)
  double min_idle_seconds = 5;  // the node must have been idle this long before a trial starts
  int frames_per_choice = 3;    // frames of a shot each choice is tried on
  int reference_factor = 4;     // references render this many times the job's samples
  // After this many swaps to a technique on a scene, none of them saving time, no more swaps to
  // it are tried there (until its camera or lights change); 0: every swap is tried.
  int skip_losing_after = 3;
};

struct NodeConfig {
  std::string listen = kDefaultListen;
  std::string state_dir;   // database, outputs and logs live here
  int render_threads = 0;  // 0 = all cores
  // Rebuild degraded deforming BVHs on a background thread (renderer::RendererOptions).
  bool async_bvh_rebuild = false;
  // On SIGTERM the running frame stops at its next sample pass (checkpointed); one still
  // rendering after this many seconds is stopped mid-pass and requeued. Keep the systemd unit's
  // TimeoutStopSec above it.
  int shutdown_grace_seconds = 60;
  Limits limits;
  CheckpointConfig checkpoint;
  IdleConfig idle;
  std::vector<std::string> auth_tokens;  // non-empty: every RPC needs one of them
  // TLS: PEM files of the server's certificate chain and key. With a client CA the node asks
  // every client for a certificate signed by it (mutual TLS).
  std::string tls_cert;
  std::string tls_key;
  std::string tls_client_ca;
  // Directories jobs may read scenes from and write outputs to (plus the state directory).
  // Empty: no confinement.
  std::vector<std::string> roots;
  // Prometheus text endpoint (GET /metrics), host:port; empty: off.
  std::string metrics_listen;
};

// $XDG_STATE_HOME/rendernode, else $HOME/.local/state/rendernode, else /tmp/rendernode-$UID.
std::string DefaultStateDir();

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_NODE_NODE_CONFIG_H_
