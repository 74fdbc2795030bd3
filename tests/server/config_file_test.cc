#include "server/app/config_file.h"

#include <map>
#include <string>

#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "server/api/auth.h"
#include "tests/test_util.h"

namespace rendernode::server {
namespace {

using ::testing::HasSubstr;

TEST(ConfigFileTest, TheExampleDocumentsTheDefaults) {
  NodeConfig config;
  config.listen = "changed";
  config.limits.max_depth = 3;
  ASSERT_TRUE(
      ApplyConfigFile(testing::SourcePath("deploy/rendernoded.example.toml"), &config).ok());
  const NodeConfig defaults;
  EXPECT_EQ(config.listen, defaults.listen);
  EXPECT_EQ(config.state_dir, defaults.state_dir);
  EXPECT_EQ(config.render_threads, defaults.render_threads);
  EXPECT_EQ(config.async_bvh_rebuild, defaults.async_bvh_rebuild);
  EXPECT_EQ(config.limits.max_width, defaults.limits.max_width);
  EXPECT_EQ(config.limits.max_height, defaults.limits.max_height);
  EXPECT_EQ(config.limits.max_pixels, defaults.limits.max_pixels);
  EXPECT_EQ(config.limits.max_samples_per_pixel, defaults.limits.max_samples_per_pixel);
  EXPECT_EQ(config.limits.max_depth, defaults.limits.max_depth);
  EXPECT_EQ(config.limits.max_frames_per_job, defaults.limits.max_frames_per_job);
  EXPECT_EQ(config.limits.max_queue_length, defaults.limits.max_queue_length);
  EXPECT_EQ(config.limits.max_job_memory_mb, defaults.limits.max_job_memory_mb);
  EXPECT_EQ(config.checkpoint.samples_per_pass, defaults.checkpoint.samples_per_pass);
  EXPECT_EQ(config.checkpoint.interval_seconds, defaults.checkpoint.interval_seconds);
  EXPECT_EQ(config.limits.max_bundle_mb, defaults.limits.max_bundle_mb);
  EXPECT_EQ(config.roots, defaults.roots);
  EXPECT_EQ(config.tls_cert, defaults.tls_cert);
  EXPECT_EQ(config.tls_key, defaults.tls_key);
  EXPECT_EQ(config.tls_client_ca, defaults.tls_client_ca);
  EXPECT_EQ(config.metrics_listen, defaults.metrics_listen);
}

TEST(ConfigFileTest, TlsFilesGoTogether) {
  NodeConfig config;
  EXPECT_THAT(
      std::string(
          ApplyConfigText("[security]\ntls_cert = \"/c.pem\"\n", "t.toml", &config).message()),
      HasSubstr("security.tls_key: tls_cert and tls_key go together"));
  config = NodeConfig{};
  EXPECT_THAT(
      std::string(ApplyConfigText("[security]\ntls_client_ca = \"/ca.pem\"\n", "t.toml", &config)
                      .message()),
      HasSubstr("security.tls_client_ca"));
  config = NodeConfig{};
  ASSERT_TRUE(ApplyConfigText("[security]\ntls_cert = \"/c.pem\"\ntls_key = \"/k.pem\"\n", "t.toml",
                              &config)
                  .ok());
  EXPECT_EQ(config.tls_key, "/k.pem");
}

TEST(ConfigFileTest, ReadsRootsAndRejectsRelativeOnes) {
  NodeConfig config;
  ASSERT_TRUE(
      ApplyConfigText("[paths]\nroots = [\"/mnt/projects\", \"/srv/renders\"]\n", "p.toml", &config)
          .ok());
  EXPECT_EQ(config.roots, (std::vector<std::string>{"/mnt/projects", "/srv/renders"}));
  absl::Status bad = ApplyConfigText("[paths]\nroots = [\"projects\"]\n", "p.toml", &config);
  EXPECT_THAT(std::string(bad.message()), HasSubstr("paths.roots"));
}

TEST(ConfigFileTest, ReadsTheCheckpointTable) {
  NodeConfig config;
  EXPECT_EQ(config.checkpoint.pass_seconds, 2);
  ASSERT_TRUE(ApplyConfigText(
                  "[checkpoint]\nsamples_per_pass = 4\npass_seconds = 0.5\ninterval_seconds = 0\n",
                  "c.toml", &config)
                  .ok());
  EXPECT_EQ(config.checkpoint.samples_per_pass, 4);
  EXPECT_EQ(config.checkpoint.pass_seconds, 0.5);
  EXPECT_EQ(config.checkpoint.interval_seconds, 0);
  ASSERT_TRUE(ApplyConfigText("[checkpoint]\npass_seconds = 0\n", "c.toml", &config).ok());
  EXPECT_EQ(config.checkpoint.pass_seconds, 0);
  for (const char* bad_seconds : {"-1", "1e9", "\"soon\""}) {
    absl::Status bad = ApplyConfigText(absl::StrCat("[checkpoint]\npass_seconds = ", bad_seconds),
                                       "c.toml", &config);
    EXPECT_THAT(std::string(bad.message()), HasSubstr("checkpoint.pass_seconds")) << bad_seconds;
  }
  absl::Status bad = ApplyConfigText("[checkpoint]\nsamples_per_pass = 0\n", "c.toml", &config);
  EXPECT_THAT(std::string(bad.message()), HasSubstr("checkpoint.samples_per_pass"));
  bad = ApplyConfigText("[checkpoint]\nevery = 3\n", "c.toml", &config);
  EXPECT_THAT(std::string(bad.message()), HasSubstr("checkpoint.every: unknown key"));
}

TEST(ConfigFileTest, AppliesOnlyWhatTheFileSets) {
  NodeConfig config;
  ASSERT_TRUE(ApplyConfigText("threads = 3\nasync_bvh_rebuild = true\n[limits]\nmax_depth = 9\n",
                              "n.toml", &config)
                  .ok());
  EXPECT_EQ(config.render_threads, 3);
  EXPECT_TRUE(config.async_bvh_rebuild);
  EXPECT_EQ(config.limits.max_depth, 9);
  EXPECT_EQ(config.listen, NodeConfig{}.listen);
}

TEST(ConfigFileTest, BadFilesNameTheKey) {
  struct Case {
    std::string text, fragment;
  };
  for (const Case& c : std::vector<Case>{
           {"lisen = \"x\"", "n.toml: lisen: unknown key"},
           {"[limits]\nmax_spp = 4", "n.toml: limits.max_spp: unknown key"},
           {"threads = \"four\"", "threads: expected an integer"},
           {"async_bvh_rebuild = \"yes\"", "async_bvh_rebuild: expected true or false"},
           {"threads = 5000", "threads: value 5000 is outside"},
           {"listen = 3", "listen: expected a string"},
           {"limits = 3", "limits: expected a table"},
           {"threads = = 2", "n.toml:1:"},
       }) {
    NodeConfig config;
    const absl::Status s = ApplyConfigText(c.text, "n.toml", &config);
    EXPECT_TRUE(absl::IsInvalidArgument(s)) << c.text << ": " << s;
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.fragment)) << c.text;
  }
  NodeConfig config;
  EXPECT_TRUE(absl::IsNotFound(ApplyConfigFile("/nonexistent/rendernoded.toml", &config)));
}

TEST(ConfigFileTest, ReadsTokensAndRejectsWeakOnes) {
  NodeConfig config;
  ASSERT_TRUE(ApplyConfigText("[security]\ntokens = [\"0123456789abcdef\", \"fedcba9876543210xy\"]",
                              "n.toml", &config)
                  .ok());
  EXPECT_EQ(config.auth_tokens.size(), 2u);
  const absl::Status weak = ApplyConfigText("[security]\ntokens = [\"short\"]", "n.toml", &config);
  EXPECT_THAT(std::string(weak.message()), HasSubstr("security.tokens"));
  EXPECT_FALSE(ApplyConfigText("[security]\ntoken = \"x\"", "n.toml", &config).ok());
}

TEST(AuthTest, ConstantTimeCompareAndLoopbackDetection) {
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abcd"));
  EXPECT_TRUE(IsLoopbackListen("127.0.0.1:50651"));
  EXPECT_TRUE(IsLoopbackListen("127.3.2.1:0"));
  EXPECT_TRUE(IsLoopbackListen("localhost:1"));
  EXPECT_TRUE(IsLoopbackListen("[::1]:5"));
  EXPECT_FALSE(IsLoopbackListen("0.0.0.0:50651"));
  EXPECT_FALSE(IsLoopbackListen("[::]:50651"));
  EXPECT_FALSE(IsLoopbackListen("10.1.2.3:50651"));
}

TEST(ConfigFileTest, TheEnvironmentOverridesTheFile) {
  std::map<std::string, std::string> env = {{"RENDERNODE_LISTEN", "127.0.0.1:7"},
                                            {"RENDERNODE_THREADS", "2"}};
  auto getenv = [&](const char* name) -> const char* {
    auto it = env.find(name);
    return it == env.end() ? nullptr : it->second.c_str();
  };
  NodeConfig config;
  ASSERT_TRUE(ApplyConfigText("listen = \"0.0.0.0:1\"\nthreads = 1", "n.toml", &config).ok());
  ASSERT_TRUE(ApplyEnvironment(getenv, &config).ok());
  EXPECT_EQ(config.listen, "127.0.0.1:7");
  EXPECT_EQ(config.render_threads, 2);
  env["RENDERNODE_THREADS"] = "lots";
  const absl::Status bad = ApplyEnvironment(getenv, &config);
  EXPECT_TRUE(absl::IsInvalidArgument(bad));
  EXPECT_THAT(std::string(bad.message()), HasSubstr("RENDERNODE_THREADS"));
}

}  // namespace
}  // namespace rendernode::server
