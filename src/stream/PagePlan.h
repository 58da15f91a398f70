#pragma once
/// @file PagePlan.h
/// The page table's flags (shaders/include/Shared.h's page codes) of one pyramid level under a
/// transfer function, decided once per TF from the store's brick summaries: a brick that is
/// background only (with its neighbours) is constant, one the TF hides is skipped, and every
/// other brick is visible and streamed when a ray asks for it.

#include "classify/TransferFunction.h"
#include "store/StoreReader.h"

#include <cstdint>
#include <vector>

namespace volcast::stream {

/// One level's pages in the page table of every level.
struct LevelPlan {
    int64_t offset = 0;  ///< first page of the level in the page table
    store::LevelLayout layout;
    int64_t constant = 0, transparent = 0, visible = 0;  ///< bricks of each kind
};

/// Writes @p plan.layout.brickCount() page codes (no slot, plus flags) to @p pages and counts
/// them in @p plan. @p gradientFromStore: samples read the stored gradient magnitudes (whose
/// ranges the summaries hold); otherwise only a TF transparent for every magnitude may skip.
void planLevel(const store::StoreReader& reader, const TransferFunction& tf, int level,
               bool gradientFromStore, LevelPlan& plan, uint32_t* pages);

/// The pages of every level of a store, levels one after the other.
struct PageTable {
    std::vector<LevelPlan> plans;
    std::vector<uint32_t> codes;
    int64_t visible() const;
};

/// planLevel for every level of @p reader's store.
PageTable planPages(const store::StoreReader& reader, const TransferFunction& tf,
                    bool gradientFromStore);

/// The brick of local page @p local (x fastest) of a level of layout @p L.
inline store::Index3 brickOfPage(const store::LevelLayout& L, int64_t local) {
    return {local % L.bricks[0], local / L.bricks[0] % L.bricks[1],
            local / (L.bricks[0] * L.bricks[1])};
}

}  // namespace volcast::stream
