// The schema's history, append-only: migration N is applied once, in order, in its own
// transaction, and recorded in `schema_migrations`. Never edit a released migration; add one.
#ifndef RENDERNODE_DB_MIGRATIONS_H_
#define RENDERNODE_DB_MIGRATIONS_H_

#include <vector>

namespace rendernode::db {

struct Migration {
  int version;
  const char* name;
  const char* sql;
};

// The schema's history; the last entry is the current version.
const std::vector<Migration>& Migrations();

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_MIGRATIONS_H_
