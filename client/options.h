// What every rendernode command shares, without the RPC machinery: exit codes and the global
// options (node address, credentials, output format).
#ifndef RENDERNODE_CLIENT_OPTIONS_H_
#define RENDERNODE_CLIENT_OPTIONS_H_

#include <string>

namespace rendernode::client {

// Exit codes of every command.
enum ExitCode : int {
  kExitOk = 0,
  kExitJobFailed = 1,    // the job failed or was cancelled
  kExitUsage = 2,        // bad command line, or the node rejected the request
  kExitUnavailable = 3,  // the node could not be reached, or is drained / shutting down
};

struct GlobalOptions {
  std::string node = "127.0.0.1:50651";
  bool json = false;
  std::string token;  // bearer token for nodes that require one
  // TLS: on with `tls` or any of the files. PEM contents (read by LoadTlsFiles), not paths.
  bool tls = false;
  std::string ca_file, cert_file, key_file;
  std::string ca_pem, cert_pem, key_pem;
};

// Reads the TLS files named in `options`; false (with a message on stderr) if one is missing
// or not PEM, or only one of cert/key is given.
bool LoadTlsFiles(GlobalOptions* options);

}  // namespace rendernode::client

#endif  // RENDERNODE_CLIENT_OPTIONS_H_
