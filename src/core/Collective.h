#pragma once
/// @file Collective.h
/// The processes one job is split across: the ranks of an MPI job, or this process alone (the
/// default, with trivial operations). Work that runs on several ranks goes in phases; each
/// phase ends in agree(), so that a failure on any rank stops every rank at the same point,
/// with the failing rank's message, and nobody waits forever for a rank that gave up.

#include <cstdint>
#include <exception>
#include <string>
#include <vector>

namespace volcast {

class Collective {
public:
    virtual ~Collective() = default;
    virtual int rank() const = 0;
    virtual int size() const = 0;

    /// Every rank's @p bytes, by rank (on every rank).
    virtual std::vector<std::string> allGather(const std::string& bytes) = 0;
    /// Element-wise sum, minimum or maximum of @p values over the ranks, on every rank.
    virtual void sum(std::vector<int64_t>& values) = 0;
    virtual void min(std::vector<double>& values) = 0;
    virtual void max(std::vector<double>& values) = 0;
    /// Rank @p root's @p bytes, on every rank.
    virtual std::string broadcast(const std::string& bytes, int root) = 0;

    /// Ends a phase: every rank passes how its part went (null: it succeeded). Returns when all
    /// succeeded; otherwise throws, on every rank, the lowest failing rank's Error (category
    /// and message, the message prefixed "rank R of N: " unless every rank failed alike).
    void agree(const std::exception_ptr& failure);
    /// Runs @p phase, then agree() with its outcome.
    template <typename F>
    void phase(F&& body) {
        std::exception_ptr failure;
        try {
            body();
        } catch (...) {
            failure = std::current_exception();
        }
        agree(failure);
    }
    /// Whether an agree() has thrown: every rank knows of the failure, so a front end reports
    /// it once (rank 0) and ends normally, instead of aborting the job.
    bool agreedFailure() const { return mAgreedFailure; }

private:
    bool mAgreedFailure = false;
};

/// This process alone.
Collective& soloCollective();

}  // namespace volcast
