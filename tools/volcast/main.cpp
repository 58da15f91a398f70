// volcast <command>: the one command-line front end. Each command lives in Commands.cpp.
#include "Commands.h"
#include "core/Error.h"
#include "core/Version.h"

#include <cstdio>
#include <iostream>

using namespace volcast;

static void printOverview() {
    std::cout << "volcast " << version()
              << ": sparse, out-of-core volume rendering of scans\n\nusage: volcast <command> "
                 "[options]\n\ncommands:\n";
    for (const auto& c : cli::commands())
        std::cout << "  " << c.name << std::string(10 - c.name.size(), ' ') << c.summary << "\n";
    std::cout << "\n'volcast help <command>' for the options of one command.\n";
}

int main(int argc, char** argv) {
    // Library messages name options by key; on the command line they are flags.
    setOptionSpelling([](std::string_view key) { return "--" + std::string(key); });
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty()) {
        printOverview();
        return 2;
    }
    const std::string command = args[0];
    if (command == "--version" || command == "version") {
        std::cout << "volcast " << version() << "\n";
        return 0;
    }
    if (command == "help" || command == "--help" || command == "-h") {
        if (args.size() < 2) {
            printOverview();
            return 0;
        }
        for (const auto& c : cli::commands())
            if (c.name == args[1]) {
                std::cout << cli::helpText(c);
                return 0;
            }
        std::fprintf(stderr, "volcast: no command '%s' (see 'volcast help')\n", args[1].c_str());
        return 2;
    }
    for (const auto& c : cli::commands()) {
        if (c.name != command) continue;
        try {
            std::vector<std::string> rest(args.begin() + 1, args.end());
            for (const auto& a : rest)
                if (a == "--help" || a == "-h") {
                    std::cout << cli::helpText(c);
                    return 0;
                }
            return c.run(cli::parse(c, rest));
        } catch (const Error& e) {
            std::fprintf(stderr, "volcast %s: error: %s\n", command.c_str(), e.what());
            return e.category() == ErrorCategory::Usage ? 2 : 1;
        } catch (const std::exception& e) {
            std::fprintf(stderr, "volcast %s: error: %s\n", command.c_str(), e.what());
            return 1;
        }
    }
    std::fprintf(stderr, "volcast: no command '%s' (see 'volcast help')\n", command.c_str());
    return 2;
}
