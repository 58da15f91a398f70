#include "core/Collective.h"

#include "core/Error.h"

#include <algorithm>

namespace volcast {
namespace {

class Solo final : public Collective {
public:
    int rank() const override { return 0; }
    int size() const override { return 1; }
    std::vector<std::string> allGather(const std::string& bytes) override { return {bytes}; }
    void sum(std::vector<int64_t>&) override {}
    void min(std::vector<double>&) override {}
    void max(std::vector<double>&) override {}
    std::string broadcast(const std::string& bytes, int) override { return bytes; }
};

/// A failure as bytes: its category's index, then its message ("" when it succeeded).
std::string describe(const std::exception_ptr& failure) {
    if (!failure) return {};
    try {
        std::rethrow_exception(failure);
    } catch (const Error& e) {
        return char('0' + int(e.category())) + e.message();
    } catch (const std::exception& e) {
        return char('0' + int(ErrorCategory::Internal)) + std::string(e.what());
    } catch (...) {
        return char('0' + int(ErrorCategory::Internal)) + std::string("unknown exception");
    }
}

}  // namespace

void Collective::agree(const std::exception_ptr& failure) {
    if (size() == 1) {
        if (failure) {
            mAgreedFailure = true;
            std::rethrow_exception(failure);
        }
        return;
    }
    const std::vector<std::string> outcomes = allGather(describe(failure));
    const bool everyRankAlike = std::all_of(outcomes.begin(), outcomes.end(),
                                            [&](const auto& o) { return o == outcomes[0]; });
    for (size_t r = 0; r < outcomes.size(); ++r) {
        if (outcomes[r].empty()) continue;
        mAgreedFailure = true;
        // The same error everywhere (a bad option, a missing input) needs no rank to find it.
        throw Error(ErrorCategory(outcomes[r][0] - '0'),
                    everyRankAlike ? outcomes[r].substr(1)
                                   : str("rank ", r, " of ", size(), ": ", outcomes[r].substr(1)));
    }
}

Collective& soloCollective() {
    static Solo solo;
    return solo;
}

}  // namespace volcast
