#pragma once
/// @file Progress.h
/// A progress bar for long work (pbrt's ProgressReporter): drawn on stderr only when stderr is
/// a terminal and the verbosity is not quiet; thread-safe update().

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

namespace volcast {

/// The fraction of the work done, in [0, 1]: called at most ~10 times a second from one
/// thread at a time, and with 1 at the end.
using ProgressCallback = std::function<void(double fraction)>;

class Progress {
public:
    /// @p total work units (e.g. voxels); @p title shown before the bar; @p callback, when
    /// set, is told the fraction done as well.
    Progress(int64_t total, std::string title, ProgressCallback callback = {});
    ~Progress();
    Progress(const Progress&) = delete;
    Progress& operator=(const Progress&) = delete;

    /// Adds @p units of finished work; redraws at most ~10 times a second.
    void update(int64_t units);
    /// Draws the final state and ends the line.
    void done();
    double elapsedSeconds() const;

private:
    void draw(bool final);

    int64_t mTotal;
    std::string mTitle;
    ProgressCallback mCallback;
    std::atomic<int64_t> mDone{0};
    bool mEnabled;
    bool mFinished = false;
    std::chrono::steady_clock::time_point mStart;
    std::chrono::steady_clock::time_point mLastDraw;
    std::mutex mMutex;
};

}  // namespace volcast
