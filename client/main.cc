// rendernode: command-line client of rendernoded. Parses the global options (node address,
// credentials, output format) and runs the chosen command (client/commands/).
#include <cstdlib>
#include <utility>

#include <CLI/CLI.hpp>

#include "client/commands/command.h"
#include "client/options.h"

namespace rc = rendernode::client;

namespace {

// Defaults from the environment, overridden by flags.
void AddGlobalOptions(CLI::App& app, rc::GlobalOptions* global) {
  if (const char* node = std::getenv("RENDERNODE_NODE"); node != nullptr && *node != '\0') {
    global->node = node;
  }
  if (const char* token = std::getenv("RENDERNODE_TOKEN"); token != nullptr) {
    global->token = token;
  }
  for (auto [env, target] : {std::pair{"RENDERNODE_CA", &global->ca_file},
                             std::pair{"RENDERNODE_CERT", &global->cert_file},
                             std::pair{"RENDERNODE_KEY", &global->key_file}}) {
    if (const char* v = std::getenv(env); v != nullptr) {
      *target = v;
    }
  }
  app.add_option("--node", global->node, "Node address host:port (env RENDERNODE_NODE)")
      ->capture_default_str();
  app.add_flag("--json", global->json, "Machine-readable JSON output");
  app.add_option("--token", global->token,
                 "Bearer token for nodes that require one (env RENDERNODE_TOKEN)");
  app.add_flag("--tls", global->tls, "Connect with TLS, trusting the system's CAs");
  app.add_option("--ca", global->ca_file,
                 "Connect with TLS, trusting this CA's PEM certificate (env RENDERNODE_CA)");
  app.add_option("--cert", global->cert_file,
                 "Client certificate for mutual TLS, PEM (env RENDERNODE_CERT)");
  app.add_option("--key", global->key_file, "Private key of --cert, PEM (env RENDERNODE_KEY)");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rendernode: submit and follow render jobs on a rendernoded node"};
  app.footer(rc::kExitCodes);
  app.require_subcommand(1);
  rc::GlobalOptions global;
  AddGlobalOptions(app, &global);
  const auto commands = rc::AllCommands();
  for (const auto& command : commands) {
    command->Register(app);
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? rc::kExitOk : rc::kExitUsage;
  }
  if (!rc::LoadTlsFiles(&global)) {
    return rc::kExitUsage;
  }
  for (const auto& command : commands) {
    if (command->Chosen()) {
      return command->Run(global);
    }
  }
  return rc::kExitUsage;
}
