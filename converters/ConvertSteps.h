#pragma once
/// @file ConvertSteps.h
/// The steps of a conversion that a single process and a split one share: the plane reader
/// thread, the level-0 statistics, the checks and the manifest's layout (Convert.cpp).

#include "converters/Convert.h"
#include "converters/Pipeline.h"
#include "core/Collective.h"
#include "core/Error.h"

#include <condition_variable>
#include <exception>
#include <functional>
#include <limits>
#include <mutex>
#include <thread>

namespace volcast {

constexpr int HISTOGRAM_BINS = 256;

/// Reads planes on a thread of its own so that file I/O and decompression overlap the
/// bricking; at most @p capacity planes wait in memory.
class PlaneReader {
public:
    /// @p onPlane(z, plane) runs on the reader thread for each plane before it is queued.
    /// Reads planes [first, end) (end -1: the last plane).
    PlaneReader(VolumeSource& source, int64_t capacity,
                std::function<void(int64_t, Plane&)> onPlane, int64_t first = 0, int64_t end = -1)
        : mSource(source),
          mCapacity(capacity),
          mOnPlane(std::move(onPlane)),
          mPlaneSize(size_t(source.info().dims[0] * source.info().dims[1])),
          mFirst(first),
          mEnd(end < 0 ? source.info().dims[2] : end),
          mThread([this] { run(); }) {}
    ~PlaneReader() {
        {
            std::lock_guard<std::mutex> lock(mMutex);
            mStop = true;
        }
        mCv.notify_all();
        mThread.join();
    }
    /// The next plane; rethrows the reader's error.
    Plane next() {
        std::unique_lock<std::mutex> lock(mMutex);
        mCv.wait(lock, [&] { return !mQueue.empty() || mError; });
        if (mQueue.empty()) std::rethrow_exception(mError);
        Plane p = std::move(mQueue.front());
        mQueue.pop_front();
        mCv.notify_all();
        return p;
    }

private:
    void run() {
        try {
            mSource.selectPlanes(mFirst, mEnd);
            for (int64_t z = mFirst; z < mEnd; ++z) {
                Plane p(mPlaneSize);
                mSource.readPlanes(1, p.data());
                mOnPlane(z, p);
                std::unique_lock<std::mutex> lock(mMutex);
                mCv.wait(lock, [&] { return mStop || int64_t(mQueue.size()) < mCapacity; });
                if (mStop) return;
                mQueue.push_back(std::move(p));
                mCv.notify_all();
            }
        } catch (...) {
            std::lock_guard<std::mutex> lock(mMutex);
            mError = std::current_exception();
            mCv.notify_all();
        }
    }

    VolumeSource& mSource;
    int64_t mCapacity;
    std::function<void(int64_t, Plane&)> mOnPlane;
    size_t mPlaneSize;
    int64_t mFirst, mEnd;
    std::mutex mMutex;
    std::condition_variable mCv;
    std::deque<Plane> mQueue;
    std::exception_ptr mError;
    bool mStop = false;
    std::thread mThread;
};

struct ValueStats {
    double min = std::numeric_limits<double>::infinity();
    double max = -std::numeric_limits<double>::infinity();
};

/// Voxel value statistics of level 0: range, histogram, NaN handling, the background range,
/// float rounding. Replacements happen here, before any gradient or level is computed, so that
/// the store is consistent with the values it holds.
class InputScanner {
public:
    InputScanner(const VolumeInfo& info, NanPolicy policy, float replacement,
                 std::optional<std::array<double, 2>> backgroundRange)
        : mInfo(info),
          mPolicy(policy),
          mReplacement(replacement),
          mBackgroundRange(backgroundRange) {
        const DType t = info.dtype;
        // 8/16-bit data: an exact table of every value, rebinned at the end.
        mExactTable = dtypeSize(t) <= 2 && t != DType::Float32 && t != DType::Float64;
        if (mExactTable) {
            mTableOffset = (t == DType::Int8) ? 128 : (t == DType::Int16) ? 32768 : 0;
            mTable.assign(t == DType::UInt8 || t == DType::Int8 ? 256 : 65536, 0);
        }
    }

    bool needsRangePass() const { return !mExactTable; }

    /// First pass for 32/64-bit data: the range, so that the histogram can bin in one pass.
    void observeRange(const Plane& p) {
        for (float v : p) {
            if (!std::isfinite(v)) continue;  // reported (or replaced) in the main pass
            if (inBackgroundRange(v)) v = mReplacement;
            // -0 counts as +0: a range's zero has one sign, whichever process saw it first.
            mRange.min = std::min(mRange.min, double(v) + 0.0);
            mRange.max = std::max(mRange.max, double(v) + 0.0);
        }
    }
    void finishRange() {
        if (!(mRange.min <= mRange.max)) mRange.min = mRange.max = mReplacement;
        mBins.assign(HISTOGRAM_BINS, 0);
    }

    /// Applies the NaN policy to plane @p z in place and accumulates the statistics, unless
    /// not @p counted (a halo plane that another process counts).
    void scan(int64_t z, Plane& p, bool counted = true) {
        const int64_t nx = mInfo.dims[0];
        for (size_t i = 0; i < p.size(); ++i) {
            float& v = p[i];
            if (!std::isfinite(v)) {
                if (mPolicy == NanPolicy::Error)
                    fail(ErrorCategory::Input, mInfo.source, ": voxel (", int64_t(i) % nx, ", ",
                         int64_t(i) / nx, ", ", z, ") is ", v, " as float32",
                         mInfo.dtype == DType::Float64 ? " (non-finite or out of float32 range)"
                                                       : "",
                         "; ", optionName("nan"), " background replaces non-finite values");
                v = mReplacement;
                mNanReplaced += counted;
            } else if (inBackgroundRange(v)) {
                v = mReplacement;
                mRangeReplaced += counted;
            }
            if (!counted) continue;
            if (mExactTable) {
                ++mTable[size_t(int64_t(v) + mTableOffset)];
            } else {
                if (mRange.max > mRange.min) {
                    const double t = (double(v) - mRange.min) / (mRange.max - mRange.min);
                    ++mBins[size_t(std::clamp(int(t * HISTOGRAM_BINS), 0, HISTOGRAM_BINS - 1))];
                } else {
                    ++mBins[0];
                }
            }
        }
    }

    void finish(store::StoreManifest& m) {
        if (mExactTable) {
            for (size_t i = 0; i < mTable.size(); ++i)
                if (mTable[i]) {
                    const double v = double(int64_t(i) - mTableOffset);
                    mRange.min = std::min(mRange.min, v);
                    mRange.max = std::max(mRange.max, v);
                }
            mBins.assign(HISTOGRAM_BINS, 0);
            for (size_t i = 0; i < mTable.size(); ++i)
                if (mTable[i]) {
                    const double v = double(int64_t(i) - mTableOffset);
                    const double t = mRange.max > mRange.min
                                         ? (v - mRange.min) / (mRange.max - mRange.min)
                                         : 0.0;
                    mBins[size_t(std::clamp(int(t * HISTOGRAM_BINS), 0, HISTOGRAM_BINS - 1))] +=
                        mTable[i];
                }
        }
        m.valueRange = {mRange.min, mRange.max};
        m.histogram.min = mRange.min;
        m.histogram.max = mRange.max;
        m.histogram.counts = mBins;
        m.nanVoxelsReplaced = mNanReplaced;
        m.backgroundRange = mBackgroundRange;
        m.backgroundRangeVoxels = mRangeReplaced;
    }

    int64_t nanReplaced() const { return mNanReplaced; }
    int64_t rangeReplaced() const { return mRangeReplaced; }

    /// What a split conversion adds up over its processes: the range the first pass saw, then
    /// the counts (histogram table or bins, replaced voxels) of the planes each counted.
    std::array<double, 2> observedRange() const { return {mRange.min, mRange.max}; }
    void setObservedRange(const std::array<double, 2>& r) { mRange = {r[0], r[1]}; }
    std::vector<int64_t> tallies() const {
        std::vector<int64_t> t = mExactTable ? mTable : mBins;
        t.push_back(mNanReplaced);
        t.push_back(mRangeReplaced);
        return t;
    }
    void setTallies(const std::vector<int64_t>& t) {
        std::vector<int64_t>& counts = mExactTable ? mTable : mBins;
        CHECK_EQ(t.size(), counts.size() + 2);
        std::copy(t.begin(), t.end() - 2, counts.begin());
        mNanReplaced = t[t.size() - 2];
        mRangeReplaced = t.back();
    }

private:
    bool inBackgroundRange(float v) const {
        return mBackgroundRange && double(v) >= (*mBackgroundRange)[0] &&
               double(v) <= (*mBackgroundRange)[1];
    }

    const VolumeInfo& mInfo;
    NanPolicy mPolicy;
    float mReplacement;
    std::optional<std::array<double, 2>> mBackgroundRange;
    int64_t mRangeReplaced = 0;
    bool mExactTable = false;
    int64_t mTableOffset = 0;
    std::vector<int64_t> mTable;
    std::vector<int64_t> mBins;
    ValueStats mRange;
    int64_t mNanReplaced = 0;
};

/// Planes of the reader's queue that @p budget leaves room for (Convert.cpp); Error(Input)
/// naming the source when not even two fit.
int64_t queuePlanes(const VolumeInfo& info, const ConvertOptions& options, int64_t budget);

/// The checks before anything is written: brick layout and spacing (Error(Usage) /
/// Error(Input)).
void checkSource(const VolumeInfo& info, const ConvertOptions& options);
/// The manifest's layout for @p info and @p options: geometry, channels, levels; statistics
/// come later. Checks the remaining options first (format version, compression, background
/// range).
store::StoreManifest planManifest(const VolumeInfo& info, const ConvertOptions& options);

/// Keeps freed heap memory for the next planes and bricks instead of returning it (see
/// Convert.cpp).
void tuneAllocator();

/// What convertToStore() returns, from the finished manifest and writer.
ConvertSummary summarise(const store::StoreManifest& m, const store::StoreWriter& writer,
                         const InputScanner& scanner, double seconds);
/// The first pass over planes [first, end): the value range into @p range and the adaptive
/// estimator's noise level into @p noise (either may be null).
void firstPass(VolumeSource& source, InputScanner* range, NoiseEstimator* noise, int64_t first,
               int64_t end);
/// @p noise's estimate, logged.
double noiseLevel(const VolumeInfo& info, const NoiseEstimator& noise);
/// Warns of values the store does not hold as the source did (rounded, replaced).
void reportValueChanges(const VolumeInfo& info, const ConvertSummary& s, float replacement);

/// convertToStore() split across the ranks of @p job (one or more).
ConvertSummary convertSplit(VolumeSource& source, const std::filesystem::path& output,
                            const ConvertOptions& options, Collective& job);

}  // namespace volcast
