#include "core/Progress.h"

#include "core/Log.h"

#include <algorithm>
#include <cstdio>
#include <unistd.h>

namespace volcast {

Progress::Progress(int64_t total, std::string title, ProgressCallback callback)
    : mTotal(std::max<int64_t>(total, 1)),
      mTitle(std::move(title)),
      mCallback(std::move(callback)),
      mEnabled(verbosity() != Verbosity::Quiet && ::isatty(STDERR_FILENO)),
      mStart(std::chrono::steady_clock::now()),
      mLastDraw(mStart) {}

Progress::~Progress() {
    // A bar left mid-line (on an exception) must not swallow the error message that follows.
    if (mEnabled && !mFinished) std::fputc('\n', stderr);
}

double Progress::elapsedSeconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - mStart).count();
}

void Progress::update(int64_t units) {
    mDone += units;
    if (!mEnabled && !mCallback) return;
    auto now = std::chrono::steady_clock::now();
    std::unique_lock<std::mutex> lock(mMutex, std::try_to_lock);
    if (!lock.owns_lock() || now - mLastDraw < std::chrono::milliseconds(100)) return;
    mLastDraw = now;
    if (mEnabled) draw(false);
    if (mCallback) mCallback(std::clamp(double(mDone.load()) / double(mTotal), 0.0, 1.0));
}

void Progress::done() {
    if (mFinished) return;
    std::lock_guard<std::mutex> lock(mMutex);
    mDone = mTotal;
    if (mEnabled) draw(true);
    mFinished = true;
    if (mCallback) mCallback(1.0);
}

void Progress::draw(bool final) {
    const double fraction = std::clamp(double(mDone.load()) / double(mTotal), 0.0, 1.0);
    const int width = 40;
    const int filled = int(fraction * width + 0.5);
    const double elapsed = elapsedSeconds();
    const double eta = fraction > 0 ? elapsed * (1 - fraction) / fraction : 0;
    std::fprintf(stderr, "\r%s [%.*s%*s] %5.1f%% %6.1fs%s", mTitle.c_str(), filled,
                 "########################################", width - filled, "", 100 * fraction,
                 final ? elapsed : eta, final ? "     \n" : " left");
    std::fflush(stderr);
}

}  // namespace volcast
