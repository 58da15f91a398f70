#pragma once
/// @file Cli.h
/// The command table of `volcast <command>` and a small GNU-style option parser: every
/// command's usage, options with defaults, and examples live in one table (pbrt's imgtool).

#include <functional>
#include <map>
#include <string>
#include <vector>

namespace volcast::cli {

struct OptionSpec {
    std::string name;        ///< long name without dashes: "output"
    char shortName = 0;      ///< 'o', or 0
    std::string valueName;   ///< "PATH"; empty for a flag
    std::string help;        ///< one line, with the default where there is one
};

class Args {
public:
    std::vector<std::string> positional;
    bool has(const std::string& name) const { return mValues.count(name) != 0; }
    /// The last value given for @p name (options may repeat; the last wins).
    const std::string& get(const std::string& name) const { return mValues.at(name).back(); }
    std::string getOr(const std::string& name, const std::string& fallback) const {
        return has(name) ? get(name) : fallback;
    }
    void set(const std::string& name, const std::string& value) {
        mValues[name].push_back(value);
    }

private:
    std::map<std::string, std::vector<std::string>> mValues;
};

struct CommandSpec {
    std::string name;
    std::string summary;
    std::string usage;                  ///< "volcast convert INPUT -o STORE [options]"
    std::vector<OptionSpec> options;
    std::vector<std::string> examples;
    std::function<int(const Args&)> run;
    std::string notes{};  ///< paragraphs after the options (units, conventions); may be empty
};

/// Parses @p argv (after the command name) against @p spec; throws Error(Usage) naming the
/// option for an unknown option or a missing value.
Args parse(const CommandSpec& spec, const std::vector<std::string>& argv);
/// The help text of one command.
std::string helpText(const CommandSpec& spec);

}  // namespace volcast::cli
