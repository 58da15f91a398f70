// src/core: sizes, output paths, errors.
#include "TestSupport.h"

#include "core/AllocationLimit.h"
#include "core/Error.h"
#include "core/OutputPath.h"
#include "core/System.h"

#include <gmock/gmock.h>

#include <thread>

#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <optional>

using namespace volcast;
namespace fs = std::filesystem;

TEST(ByteSize, ParsesUnits) {
    EXPECT_EQ(parseBytes("4096", "x"), 4096);
    EXPECT_EQ(parseBytes("64MiB", "x"), 64ll << 20);
    EXPECT_EQ(parseBytes("2GiB", "x"), 2ll << 30);
    EXPECT_EQ(parseBytes("1.5k", "x"), 1536);
    EXPECT_EQ(parseBytes("1GB", "x"), 1000000000ll);
    EXPECT_THROW(parseBytes("12 parsecs", "--gpu-budget"), Error);
    EXPECT_THROW(parseBytes("-1MiB", "--gpu-budget"), Error);
    EXPECT_EQ(formatBytes(1536), "1.5 KiB");
}

TEST(OutputPath, AppearsOnlyOnCommit) {
    test::TempDir dir;
    const auto target = dir / "out.txt";
    {
        OutputPath out(target, false);
        std::ofstream(out.temp()) << "partial";
        // Destroyed without commit: as if an error had been thrown.
    }
    EXPECT_FALSE(std::filesystem::exists(target));
    EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
    {
        OutputPath out(target, false);
        std::ofstream(out.temp()) << "whole";
        out.commit();
    }
    EXPECT_TRUE(std::filesystem::exists(target));
    try {
        OutputPath again(target, false);
        FAIL() << "an existing output was not refused";
    } catch (const Error& e) {
        EXPECT_THAT(e.message(), testing::HasSubstr("out.txt"));
        EXPECT_THAT(e.message(), testing::HasSubstr(optionName("force")));
    }
    {
        OutputPath replace(target, true);
        std::ofstream(replace.temp()) << "new";
        replace.commit();
    }
    std::ifstream in(target);
    std::string text;
    in >> text;
    EXPECT_EQ(text, "new");
}

TEST(OutputPath, RefusesMissingOrReadOnlyFolder) {
    test::TempDir dir;
    EXPECT_THROW(OutputPath(dir / "no/such/dir/out", false), Error);
    if (::geteuid() != 0) {  // root writes anywhere; the check is for users
        std::filesystem::create_directory(dir / "ro");
        std::filesystem::permissions(dir / "ro", std::filesystem::perms::owner_read |
                                                     std::filesystem::perms::owner_exec);
        EXPECT_THROW(OutputPath(dir / "ro/out", false), Error);
    }
}

TEST(OutputPath, RemovesPartialOutputsOfProcessesThatNoLongerRun) {
    // What a conversion killed outright leaves: its partial folder. The next output to the same
    // path removes it (and its ".old"), but not one of a live process, another machine's or
    // another output's.
    test::TempDir dir;
    const fs::path target = dir / "out.volcast";
    std::string prefix =
        OutputPath(target, false).temp().filename().string();  // ".out.volcast.partial-HOST-PID"
    prefix.resize(prefix.rfind('-') + 1);
    const pid_t child = ::fork();
    if (child == 0) ::_exit(0);
    ASSERT_GT(child, 0);
    ::waitpid(child, nullptr, 0);  // a pid that no longer runs
    const std::string dead = std::to_string(child);
    for (const std::string& name :
         {prefix + dead, prefix + dead + ".old", prefix + "1",
          std::string(".out.volcast.partial-elsewhere-") + dead,
          ".other.volcast" + prefix.substr(std::string(".out.volcast").size()) + dead}) {
        fs::create_directory(dir / name);
        std::ofstream(dir / name / "chunk.vdb") << "partial";
    }
    OutputPath next(target, false);
    EXPECT_FALSE(fs::exists(dir / (prefix + dead)));
    EXPECT_FALSE(fs::exists(dir / (prefix + dead + ".old")));
    EXPECT_TRUE(fs::exists(dir / (prefix + "1")));  // init runs
    EXPECT_TRUE(fs::exists(dir / (".out.volcast.partial-elsewhere-" + dead)));
    EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 3);
}

TEST(OutputPath, TextFileIsWholeOrAbsent) {
    test::TempDir dir;
    const auto target = dir / "stats.json";
    const std::string text(100000, 'x');
    writeTextFile(target, text, false);
    EXPECT_EQ(std::filesystem::file_size(target), text.size());
    EXPECT_THROW(writeTextFile(target, "y", false), Error);  // exists, no force
    std::filesystem::remove(target);
    const std::optional<Error> error =
        test::errorUnderFileSizeLimit(4096, [&] { writeTextFile(target, text, true); });
    ASSERT_TRUE(error) << "a refused write went unnoticed";
    EXPECT_EQ(error->category(), ErrorCategory::Io);
    EXPECT_THAT(error->message(), testing::HasSubstr("stats.json: cannot write"));
    EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(Error, OptionsAreNamedByKeyAndSpeltByTheFrontEnd) {
    EXPECT_EQ(optionName("skip-bad-slices"), "option 'skip-bad-slices'");
    setOptionSpelling([](std::string_view key) { return "--" + std::string(key); });
    EXPECT_EQ(optionName("skip-bad-slices"), "--skip-bad-slices");
    setOptionSpelling(nullptr);  // back to the library's own spelling
    EXPECT_EQ(optionName("skip-bad-slices"), "option 'skip-bad-slices'");
}

TEST(Error, CarriesCategoryAndMessage) {
    try {
        fail(ErrorCategory::Input, "scan.raw", ": truncated at byte ", 42);
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Input);
        EXPECT_EQ(e.message(), "scan.raw: truncated at byte 42");
        EXPECT_STREQ(toString(e.category()), "input");
    }
}

TEST(AllocationLimit, RefusesASingleAllocationAboveItOnThisThreadOnly) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "sanitizer builds keep their own operator new";
#else
    std::vector<char> before(size_t(8) << 20);  // no limit yet
    {
        const AllocationLimit limit(size_t(1) << 20);
        EXPECT_THROW(std::vector<char>(size_t(2) << 20), std::bad_alloc);
        EXPECT_NO_THROW(std::vector<char>(size_t(1) << 19));
        std::thread other([] { EXPECT_NO_THROW(std::vector<char>(size_t(4) << 20)); });
        other.join();
        {
            const AllocationLimit looser(size_t(16) << 20);  // nesting keeps the tighter one
            EXPECT_THROW(std::vector<char>(size_t(2) << 20), std::bad_alloc);
        }
    }
    EXPECT_NO_THROW(std::vector<char>(size_t(8) << 20));
#endif
}
