#pragma once
#include "Cli.h"

namespace volcast::cli {
/// Every command of the volcast binary, in the order `volcast help` lists them.
const std::vector<CommandSpec>& commands();
}  // namespace volcast::cli
