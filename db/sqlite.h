// Thin RAII wrappers over the SQLite C API: a connection, prepared statements and transactions.
// Not thread-safe: the owner serialises access (SqliteJobStore holds a mutex).
#ifndef RENDERNODE_DB_SQLITE_H_
#define RENDERNODE_DB_SQLITE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

struct sqlite3;
struct sqlite3_stmt;

namespace rendernode::db {

class Statement;

class Connection {
 public:
  // Opens (creating if needed) the database at `path` in WAL mode with full synchronisation
  // and foreign keys on. UNAVAILABLE if the file cannot be opened.
  static absl::StatusOr<std::unique_ptr<Connection>> Open(const std::string& path);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  absl::Status Exec(std::string_view sql);
  // Compiled statements are cached by their text: a statement returns to the cache (reset,
  // bindings cleared) when its Statement goes away, and the next Prepare of the same text
  // reuses it instead of compiling it again.
  absl::StatusOr<Statement> Prepare(std::string_view sql);
  int64_t Changes() const;
  absl::Status Error(std::string_view what) const;

 private:
  friend class Statement;
  explicit Connection(sqlite3* db) : db_(db) {}
  void Release(std::string sql, sqlite3_stmt* stmt) const;
  sqlite3* db_;
  mutable std::unordered_map<std::string, sqlite3_stmt*> cache_;
};

class Statement {
 public:
  Statement(Statement&& other) noexcept
      : stmt_(other.stmt_), conn_(other.conn_), sql_(std::move(other.sql_)) {
    other.stmt_ = nullptr;
  }
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement& operator=(Statement&&) = delete;

  // Makes the statement ready to run again with new bindings.
  Statement& Reset();
  // Binds parameters 1..N in order.
  Statement& Bind(int index, int64_t value);
  Statement& Bind(int index, double value);
  Statement& Bind(int index, std::string_view value);
  Statement& BindInt(int index, int value) { return Bind(index, static_cast<int64_t>(value)); }
  Statement& BindBlob(int index, std::string_view bytes);

  // true if a row is available, false when done.
  absl::StatusOr<bool> Step();
  absl::Status Run();  // steps to completion

  // Steps to completion, turning every row into a T with `read`.
  template <typename T, typename Read>
  absl::StatusOr<std::vector<T>> Collect(Read read) {
    std::vector<T> rows;
    for (;;) {
      absl::StatusOr<bool> row = Step();
      if (!row.ok()) {
        return row.status();
      }
      if (!*row) {
        return rows;
      }
      rows.push_back(read(*this));
    }
  }

  int64_t Int(int column) const;
  double Double(int column) const;
  std::string Text(int column) const;
  std::string Blob(int column) const;

 private:
  friend class Connection;
  Statement(sqlite3_stmt* stmt, const Connection* conn, std::string sql)
      : stmt_(stmt), conn_(conn), sql_(std::move(sql)) {}
  sqlite3_stmt* stmt_;
  const Connection* conn_;
  std::string sql_;
};

// Rolls back unless Commit() succeeded.
class Transaction {
 public:
  explicit Transaction(Connection& conn);
  ~Transaction();
  absl::Status begin_status() const { return begin_; }
  absl::Status Commit();

 private:
  Connection& conn_;
  absl::Status begin_;
  bool done_ = false;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_SQLITE_H_
