#pragma once
/// @file Parallel.h
/// A parallel loop whose errors do not cancel the work beside them.

#include <tbb/parallel_for.h>

#include <exception>
#include <mutex>

namespace volcast {

/// tbb::parallel_for over [begin, end) in which an exception from @p body does not cancel the
/// other iterations: every iteration runs, then the first exception is rethrown. An exception
/// leaving a TBB task cancels its siblings, and an OpenVDB tree destroyed in a cancelled task
/// leaks its nodes (Tree::clear frees them in a parallel_for, which then never runs): use this
/// for loops whose bodies build, read or drop OpenVDB grids and may throw.
template <typename Index, typename Body>
void parallelForAll(Index begin, Index end, const Body& body) {
    std::mutex mutex;
    std::exception_ptr first;
    tbb::parallel_for(begin, end, [&](Index i) {
        try {
            body(i);
        } catch (...) {
            const std::lock_guard<std::mutex> lock(mutex);
            if (!first) first = std::current_exception();
        }
    });
    if (first) std::rethrow_exception(first);
}

}  // namespace volcast
