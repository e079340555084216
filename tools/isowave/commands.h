#pragma once
/// \file commands.h
/// Each subcommand registers itself on the top-level CLI::App and runs when it is chosen.
#include <CLI/CLI.hpp>

namespace iso::cli {

/// Registers a subcommand; the callback it installs runs the command and throws on failure.
void register_info(CLI::App& app);
void register_render(CLI::App& app);
void register_bench(CLI::App& app);
void register_serve(CLI::App& app);
void register_token(CLI::App& app);

}  // namespace iso::cli
