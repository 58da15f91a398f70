// Splitting a series' images into volumes by the tags that tell them apart (VolumeSplit.h).

#include "converters/dicom/VolumeSplit.h"
#include "converters/dicom/DicomDetail.h"

#include <algorithm>
#include <map>
#include <numeric>
#include <optional>
#include <set>
#include <string_view>
#include <unordered_map>

namespace volcast::dicomdetail {

namespace {

std::optional<double> number(const std::string& s) {
    double v = 0;
    return parseDouble(s, v) ? std::optional<double>(v) : std::nullopt;
}

int compareComponent(const std::string& a, const std::string& b) {
    const auto na = number(a), nb = number(b);
    if (na && nb) return *na < *nb ? -1 : *na > *nb ? 1 : 0;
    if (na || nb) return na ? -1 : 1;  // numbers first
    return a.compare(b) < 0 ? -1 : a.compare(b) > 0 ? 1 : 0;
}

/// Cluster index of each image: positions within the tolerance of their neighbour share one.
std::vector<size_t> positionClusters(const std::vector<double>& positions, double tolerance) {
    std::vector<size_t> order(positions.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return positions[a] < positions[b]; });
    std::vector<size_t> cluster(positions.size(), 0);
    size_t id = 0;
    for (size_t r = 1; r < order.size(); ++r) {
        if (!(positions[order[r]] - positions[order[r - 1]] < tolerance)) ++id;
        cluster[order[r]] = id;
    }
    return cluster;
}

size_t largestCluster(const std::vector<size_t>& cluster) {
    std::unordered_map<size_t, size_t> count;
    size_t most = 0;
    for (size_t c : cluster) most = std::max(most, ++count[c]);
    return most;
}

/// Each image's key with @p values appended, as a dense id: (key, value) pairs numbered in
/// order of appearance, so that no joined text can make two keys collide.
std::vector<size_t> extendKeys(const std::vector<size_t>& keys,
                               const std::vector<std::string>& values) {
    std::map<std::pair<size_t, std::string_view>, size_t> ids;
    std::vector<size_t> out(keys.size());
    for (size_t i = 0; i < keys.size(); ++i)
        out[i] = ids.try_emplace({keys[i], values[i]}, ids.size()).first->second;
    return out;
}

/// Distinct (cluster, key) pairs and distinct keys.
std::pair<size_t, size_t> distinctCounts(const std::vector<size_t>& cluster,
                                         const std::vector<size_t>& keys) {
    std::set<std::pair<size_t, size_t>> pairs;
    std::set<size_t> distinctKeys;
    for (size_t i = 0; i < keys.size(); ++i) {
        pairs.insert({cluster[i], keys[i]});
        distinctKeys.insert(keys[i]);
    }
    return {pairs.size(), distinctKeys.size()};
}

/// The chosen candidates' indices (in priority order), or none when they cannot separate
/// every shared position.
std::vector<size_t> chooseKey(const std::vector<size_t>& cluster,
                              const std::vector<VolumeCandidate>& candidates) {
    const size_t n = cluster.size();
    const size_t mostAtOnePosition = largestCluster(cluster);
    std::vector<size_t> keys(n, 0);
    size_t separated = distinctCounts(cluster, keys).first;
    std::vector<size_t> chosen;
    for (size_t c = 0; c < candidates.size() && separated < n; ++c) {
        std::vector<size_t> trial = extendKeys(keys, candidates[c].values);
        const auto [pairs, volumes] = distinctCounts(cluster, trial);
        if (pairs <= separated || volumes > mostAtOnePosition) continue;
        keys = std::move(trial);
        separated = pairs;
        chosen.push_back(c);
    }
    if (separated < n) chosen.clear();
    return chosen;
}

}  // namespace

int compareKeyValues(const std::string& a, const std::string& b) {
    const auto ca = splitValues(a), cb = splitValues(b);
    for (size_t i = 0; i < ca.size() && i < cb.size(); ++i)
        if (const int c = compareComponent(ca[i], cb[i])) return c;
    return ca.size() < cb.size() ? -1 : ca.size() > cb.size() ? 1 : 0;
}

VolumeSplit splitVolumes(const std::vector<double>& positionMm,
                         const std::vector<VolumeCandidate>& candidates, double toleranceMm) {
    const size_t n = positionMm.size();
    VolumeSplit out;
    const std::vector<size_t> cluster = positionClusters(positionMm, toleranceMm);
    const std::vector<size_t> chosen =
        largestCluster(cluster) > 1 ? chooseKey(cluster, candidates) : std::vector<size_t>{};
    if (chosen.empty()) {
        out.volumes.emplace_back(n);
        std::iota(out.volumes[0].begin(), out.volumes[0].end(), size_t(0));
        out.labels.emplace_back();
        return out;
    }
    for (size_t c : chosen) out.by.push_back(candidates[c].name);

    // Images of one key, in image order; volumes ordered by their key values.
    std::map<std::vector<std::string>, std::vector<size_t>> byKey;
    for (size_t i = 0; i < n; ++i) {
        std::vector<std::string> key;
        for (size_t c : chosen) key.push_back(candidates[c].values[i]);
        byKey[key].push_back(i);
    }
    std::vector<std::pair<std::vector<std::string>, std::vector<size_t>>> volumes(byKey.begin(),
                                                                                  byKey.end());
    std::stable_sort(volumes.begin(), volumes.end(), [](const auto& a, const auto& b) {
        for (size_t k = 0; k < a.first.size(); ++k)
            if (const int c = compareKeyValues(a.first[k], b.first[k])) return c < 0;
        return false;
    });
    for (auto& [key, images] : volumes) {
        std::string label;
        for (size_t k = 0; k < key.size(); ++k)
            label += (k ? ", " : "") + out.by[k] + " " + (key[k].empty() ? "(none)" : key[k]);
        out.labels.push_back(std::move(label));
        out.volumes.push_back(std::move(images));
    }
    return out;
}

}  // namespace volcast::dicomdetail
