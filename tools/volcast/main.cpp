// volcast <command>: the one command-line front end. Each command lives in Commands.cpp.
#include "Commands.h"
#include "core/Error.h"
#include "core/Version.h"

#include <cstdio>
#include <iostream>
#include <memory>

#ifdef VOLCAST_MPI
#include "dist/MpiJob.h"
#endif

using namespace volcast;

namespace {
#ifdef VOLCAST_MPI
std::unique_ptr<MpiJob> gMpi;
#endif

/// Reports a command's error and returns its exit code. In an MPI job an error that every rank
/// agreed on is reported once, by rank 0; one that only this rank met ends the whole job, as
/// the other ranks would wait for this one forever.
int reportError(const std::string& command, const char* what, int code) {
    Collective& job = cli::job();
    if (job.size() > 1 && !job.agreedFailure()) {
        std::fprintf(stderr, "volcast %s: error: rank %d of %d: %s\n", command.c_str(), job.rank(),
                     job.size(), what);
#ifdef VOLCAST_MPI
        gMpi->abort(code);
#endif
    }
    if (job.rank() == 0) std::fprintf(stderr, "volcast %s: error: %s\n", command.c_str(), what);
    return code;
}
}  // namespace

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
#ifdef VOLCAST_MPI
    if (MpiJob::launched()) {
        try {
            gMpi = std::make_unique<MpiJob>(argc, argv);
        } catch (const Error& e) {
            std::fprintf(stderr, "volcast: error: %s\n", e.what());
            return 1;
        }
        cli::setJob(*gMpi);
    }
#endif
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
    if (cli::job().size() > 1 && command != "convert") {
        if (cli::job().rank() == 0)
            std::fprintf(stderr, "volcast %s: error: only convert runs on several MPI ranks\n",
                         command.c_str());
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
            // Agreed on, so that a bad command line in an MPI job is reported once.
            cli::Args parsed;
            cli::job().phase([&] { parsed = cli::parse(c, rest); });
            return c.run(parsed);
        } catch (const Error& e) {
            return reportError(command, e.what(), e.category() == ErrorCategory::Usage ? 2 : 1);
        } catch (const std::exception& e) {
            return reportError(command, e.what(), 1);
        }
    }
    std::fprintf(stderr, "volcast: no command '%s' (see 'volcast help')\n", command.c_str());
    return 2;
}
