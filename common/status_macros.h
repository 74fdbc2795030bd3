// Early-return helpers for absl::Status / absl::StatusOr (the Debian Abseil 20220623 has none).
#ifndef RENDERNODE_COMMON_STATUS_MACROS_H_
#define RENDERNODE_COMMON_STATUS_MACROS_H_

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#define RN_STATUS_CONCAT_INNER_(a, b) a##b
#define RN_STATUS_CONCAT_(a, b) RN_STATUS_CONCAT_INNER_(a, b)

// Returns the status from the enclosing function if `expr` is not OK.
#define RN_RETURN_IF_ERROR(expr)              \
  do {                                        \
    const ::absl::Status rn_status_ = (expr); \
    if (!rn_status_.ok())                     \
      return rn_status_;                      \
  } while (false)

// `lhs = value of expr`, or returns its status from the enclosing function.
#define RN_ASSIGN_OR_RETURN(lhs, expr) \
  RN_ASSIGN_OR_RETURN_IMPL_(RN_STATUS_CONCAT_(rn_statusor_, __LINE__), lhs, expr)
#define RN_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                              \
  if (!statusor.ok())                                  \
    return statusor.status();                          \
  lhs = std::move(statusor).value()

#endif  // RENDERNODE_COMMON_STATUS_MACROS_H_
