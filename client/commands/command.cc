#include <cstdio>

#include "client/commands/rpc.h"

namespace rendernode::client {

std::vector<std::unique_ptr<Command>> AllCommands() {
  std::vector<std::unique_ptr<Command>> commands;
  commands.push_back(MakeRenderCommand());
  commands.push_back(MakeEstimateCommand());
  commands.push_back(MakeJobsCommand());
  commands.push_back(MakeJobCommands());
  commands.push_back(MakeStatusCommand());
  commands.push_back(MakeUploadCommand());
  commands.push_back(MakeNodeControlCommands());
  commands.push_back(MakeFetchCommand());
  commands.push_back(MakeConstantsCommand());
  commands.push_back(MakePerformanceImageCommand());
  commands.push_back(MakeIdleCommands());
  commands.push_back(MakeMergeCommand());
  return commands;
}

bool ParseTechniques(const std::vector<std::string>& values,
                     std::string* technique,
                     std::vector<std::pair<std::string, std::string>>* overrides) {
  for (const std::string& t : values) {
    const size_t eq = t.rfind('=');
    if (t.empty() || eq == 0 || eq + 1 == t.size()) {
      std::fprintf(stderr, "error: --technique: expected NAME or OBJECT=NAME, got \"%s\"\n",
                   t.c_str());
      return false;
    }
    if (eq == std::string::npos) {
      *technique = t;
    } else {
      overrides->emplace_back(t.substr(0, eq), t.substr(eq + 1));
    }
  }
  return true;
}

std::optional<std::pair<int, int>> ParsePair(const std::string& text, const std::regex& re) {
  std::smatch m;
  if (!std::regex_match(text, m, re)) {
    return std::nullopt;
  }
  const int a = std::stoi(m[1].str());
  const int b = m[2].matched ? std::stoi(m[2].str()) : a;
  return std::make_pair(a, b);
}

int FirstFrameOf(const GlobalOptions& g, const std::string& job_id, int* frame) {
  v1::GetJobRequest get;
  get.set_job_id(job_id);
  v1::Job job;
  if (int rc = Unary(g, "get job " + job_id, get, &job, &v1::RenderNode::Stub::GetJob)) {
    return rc;
  }
  *frame = job.settings().frame_start();
  return kExitOk;
}

bool PrintedJson(const GlobalOptions& g, const google::protobuf::Message& message) {
  if (g.json) {
    std::printf("%s\n", ToJson(message).c_str());
  }
  return g.json;
}

}  // namespace rendernode::client
