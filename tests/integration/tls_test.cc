// TLS and mutual TLS with certificates made at test time by the openssl tool: a self-signed CA,
// a server certificate for 127.0.0.1 and client certificates from that CA and from a stranger.
#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"

namespace rendernode::testing {
namespace {

using ::testing::HasSubstr;

class TlsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    const std::string d = dir_->path().string();
    std::ofstream(d + "/san.ext") << "subjectAltName=IP:127.0.0.1,DNS:localhost\n";
    const std::string key = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes ";
    const std::string script =
        "set -e; cd " + d + "; for ca in ca stranger; do openssl req -x509" + key +
        "-keyout $ca.key -out $ca.pem "
        "-days 2 -subj /CN=$ca; done; "
        "openssl req" +
        key +
        "-keyout server.key -out server.csr -subj /CN=localhost; "
        "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial "
        "-out server.pem -days 2 -extfile san.ext; "
        "for who in client:ca intruder:stranger; do name=${who%%:*}; ca=${who#*:}; "
        "openssl req" +
        key +
        "-keyout $name.key -out $name.csr -subj /CN=$name; "
        "openssl x509 -req -in $name.csr -CA $ca.pem -CAkey $ca.key -CAcreateserial "
        "-out $name.pem -days 2; done";
    std::string out;
    made_ = RunCommand("bash -c '" + script + "'", &out) == 0;
    if (!made_) {
      std::fprintf(stderr, "certificate generation failed: %s\n", out.c_str());
    }
  }
  static void TearDownTestSuite() { delete dir_; }

  static std::string File(const std::string& name) { return dir_->File(name); }
  std::string Config(bool mutual) {
    std::string text = "[security]\ntls_cert = \"" + File("server.pem") + "\"\ntls_key = \"" +
                       File("server.key") + "\"\n";
    if (mutual) {
      text += "tls_client_ca = \"" + File("ca.pem") + "\"\n";
    }
    return state_.Write(mutual ? "mtls.toml" : "tls.toml", text);
  }
  int Cli(const DaemonProcess& daemon, const std::string& args, std::string* out) {
    return RunCommand(std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() + " " + args,
                      out);
  }

  static TempDir* dir_;
  static bool made_;
  TempDir state_;
};
TempDir* TlsTest::dir_ = nullptr;
bool TlsTest::made_ = false;

TEST_F(TlsTest, ServesOnlyClientsThatTrustItsCertificate) {
  ASSERT_TRUE(made_);
  DaemonProcess daemon(state_.File("state"), {"--config", Config(false)});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  EXPECT_THAT(daemon.log(), HasSubstr("(TLS;"));
  std::string out;
  EXPECT_EQ(Cli(daemon, "--ca " + File("ca.pem") + " status", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("cores"));
  EXPECT_EQ(Cli(daemon, "status", &out), 3) << out;  // plaintext client
  EXPECT_EQ(Cli(daemon, "--ca " + File("stranger.pem") + " status", &out), 3) << out;
  EXPECT_EQ(Cli(daemon, "--ca " + File("nope.pem") + " status", &out), 2);
  EXPECT_THAT(out, HasSubstr("--ca"));
}

TEST_F(TlsTest, MutualTlsRequiresAClientCertificateFromTheConfiguredCa) {
  ASSERT_TRUE(made_);
  // Mutual TLS authenticates clients, so the node may listen beyond loopback without tokens.
  DaemonProcess daemon(state_.File("state"), {"--config", Config(true), "--listen", "0.0.0.0:0"});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  EXPECT_THAT(daemon.log(), HasSubstr("(mutual TLS;"));
  const std::string ca = "--ca " + File("ca.pem") + " ";
  std::string out;
  EXPECT_EQ(
      Cli(daemon, ca + "--cert " + File("client.pem") + " --key " + File("client.key") + " status",
          &out),
      0)
      << out;
  EXPECT_EQ(Cli(daemon, ca + "status", &out), 3) << out;  // no client certificate
  EXPECT_EQ(
      Cli(daemon,
          ca + "--cert " + File("intruder.pem") + " --key " + File("intruder.key") + " status",
          &out),
      3)
      << out;
  EXPECT_EQ(Cli(daemon, ca + "--cert " + File("client.pem") + " status", &out), 2);
  EXPECT_THAT(out, HasSubstr("--cert and --key go together"));
}

TEST_F(TlsTest, AMissingCertificateStopsTheDaemonWithTheKeyNamed) {
  const std::string config = state_.Write(
      "bad.toml", "[security]\ntls_cert = \"/nonexistent/server.pem\"\ntls_key = \"/x.key\"\n");
  DaemonProcess daemon(state_.File("state"), {"--config", config});
  EXPECT_FALSE(daemon.Start());
  EXPECT_THAT(daemon.log(), HasSubstr("security.tls_cert: cannot read /nonexistent/server.pem"));
}

}  // namespace
}  // namespace rendernode::testing
