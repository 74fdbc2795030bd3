# The SQLite store: schema, migrations and typed repositories. No renderer types in here.
add_library(rendernode_db
    migrations.cc records.cc sqlite.cc sqlite_cost_repository.cc sqlite_job_store.cc
    sqlite_node_settings.cc sqlite_decision_repository.cc)
add_library(rendernode::db ALIAS rendernode_db)
target_include_directories(rendernode_db PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rendernode_db
    PUBLIC rendernode::common absl::status absl::statusor
    PRIVATE rendernode::warnings PkgConfig::SQLITE3 absl::strings)
