// Helpers for tests that drive a JobManager directly.
#ifndef RENDERNODE_TESTS_SERVER_JOB_TEST_UTIL_H_
#define RENDERNODE_TESTS_SERVER_JOB_TEST_UTIL_H_

#include <string>

#include <gtest/gtest.h>

#include "server/jobs/job_manager.h"

namespace rendernode::testing {

// Follows the job to its end through Watch and returns its last snapshot.
inline server::JobSnapshot WaitForEnd(server::JobManager& jobs, const std::string& id) {
  server::JobSnapshot last;
  const absl::Status s = jobs.Watch(
      id,
      [&](const server::JobSnapshot& snap) {
        last = snap;
        return true;
      },
      [] { return false; });
  EXPECT_TRUE(s.ok()) << s;
  return last;
}

}  // namespace rendernode::testing

#endif  // RENDERNODE_TESTS_SERVER_JOB_TEST_UTIL_H_
