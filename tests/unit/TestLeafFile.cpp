// The leaf file writer against OpenVDB's own archive writer: the same grids must give the
// same bytes, UUID aside, for every compression, value type and kind of leaf.
#include "TestSupport.h"
#include "store/LeafFile.h"
#include "store/VdbFile.h"

#include <openvdb/io/Compression.h>
#include <openvdb/io/File.h>

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <random>

namespace volcast {
namespace {

namespace io = openvdb::io;
using openvdb::Coord;

std::vector<char> fileBytes(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}

/// Leaves of every kind mask compression tells apart, in nodes spread over several upper and
/// lower nodes (negative coordinates included), for value type T from @p value.
template <typename GridT, typename Make>
typename GridT::Ptr testGrid(const std::string& name, const Make& value, bool toHalf) {
    using T = typename GridT::ValueType;
    const T background = value(-3.0);
    auto grid = GridT::create(background);
    grid->setName(name);
    grid->setSaveFloatAsHalf(toHalf);
    grid->insertMeta("volcast_units", openvdb::StringMetadata("HU"));
    grid->insertMeta("volcast_level", openvdb::Int32Metadata(2));
    grid->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> noise(-100.0, 100.0);
    const Coord origins[] = {{0, 0, 0},    {8, 0, 0},    {0, 8, 16},   {128, 0, 0},
                             {4096, 0, 0}, {-8, -8, -8}, {0, 0, 4096}, {24, 40, 56}};
    int kind = 0;
    for (const Coord& o : origins) {
        auto* leaf = grid->tree().touchLeaf(o);
        for (openvdb::Index i = 0; i < 512; ++i) {
            switch (kind) {
                case 0:
                    leaf->setValueOn(i, value(1.5));
                    break;  // constant
                case 1:
                    leaf->setValueOn(i, value(noise(rng)));
                    break;  // incompressible
                case 2:
                    if (i % 3 == 0) leaf->setValueOn(i, value(i));
                    break;  // inactive = bg
                case 3:     // one inactive value that is not the background
                    if (i % 2)
                        leaf->setValueOn(i, value(i));
                    else
                        leaf->setValueOnly(i, value(9));
                    break;
                case 4:  // two inactive values, neither the background
                    if (i % 4 == 0)
                        leaf->setValueOn(i, value(i));
                    else
                        leaf->setValueOnly(i, value(i % 4 == 1 ? 5 : 6));
                    break;
                case 5:  // the background and one other inactive value
                    if (i % 4 == 0)
                        leaf->setValueOn(i, value(i));
                    else if (i % 4 == 1)
                        leaf->setValueOnly(i, value(5));
                    break;
                case 6:  // many inactive values: no mask compression
                    if (i % 2)
                        leaf->setValueOn(i, value(i));
                    else
                        leaf->setValueOnly(i, value(i));
                    break;
                default:
                    if (i == 77) leaf->setValueOn(i, value(2));
                    break;  // one voxel
            }
        }
        ++kind;
    }
    return grid;
}

/// @p grid's leaves and a shell carrying the rest of it, as the leaf writer takes them.
template <typename GridT>
store::vdb::LeafGrid<GridT> asLeaves(const GridT& grid) {
    store::vdb::LeafGrid<GridT> g;
    g.shell = GridT::create(grid.background());
    // The metadata holds the name, class, half-float flag and vector type.
    static_cast<openvdb::MetaMap&>(*g.shell) = static_cast<const openvdb::MetaMap&>(grid);
    g.shell->setTransform(grid.constTransform().copy());
    g.leaves.reserve(grid.tree().leafCount());
    // Reversed, so that the writer has to sort them into the tree's order.
    std::vector<const typename GridT::TreeType::LeafNodeType*> leaves;
    for (auto it = grid.tree().cbeginLeaf(); it; ++it) leaves.push_back(&*it);
    for (auto it = leaves.rbegin(); it != leaves.rend(); ++it) g.leaves.emplace_back(**it);
    return g;
}

/// Offset of the first byte that differs, UUID excepted; -1 when none.
int64_t firstDifference(const std::vector<char>& a, const std::vector<char>& b) {
    constexpr size_t UUID_AT = 8 + 4 + 4 + 4 + 1, UUID_END = UUID_AT + 36;
    for (size_t i = 0; i < std::min(a.size(), b.size()); ++i)
        if (a[i] != b[i] && (i < UUID_AT || i >= UUID_END)) return int64_t(i);
    return a.size() == b.size() ? -1 : int64_t(std::min(a.size(), b.size()));
}

TEST(LeafFile, WritesTheBytesOfOpenVdbsArchiveWriterForTheSameGrids) {
    store::vdb::LeafFileWriter probe(openvdb::MetaMap(), io::COMPRESS_ACTIVE_MASK);  // initialises
    test::TempDir dir;
    const auto scalar = [](double v) { return float(v); };
    const auto vector = [](double v) { return openvdb::Vec3s(float(v), float(-v), 0.25f); };
    const std::pair<const char*, uint32_t> compressions[] = {
        {"blosc", io::COMPRESS_BLOSC | io::COMPRESS_ACTIVE_MASK},
        {"zip", io::COMPRESS_ZIP | io::COMPRESS_ACTIVE_MASK},
        {"none", io::COMPRESS_ACTIVE_MASK}};
    for (const auto& [label, compression] : compressions)
        for (bool toHalf : {false, true}) {
            SCOPED_TRACE(std::string(label) + (toHalf ? ", half" : ", float"));
            auto a = testGrid<openvdb::FloatGrid>("density@0,0,0", scalar, toHalf);
            auto b = testGrid<openvdb::Vec3SGrid>("gradient@0,0,0", vector, toHalf);
            b->setVectorType(openvdb::VEC_COVARIANT);
            auto c = testGrid<openvdb::FloatGrid>("density@1,0,0", scalar, false);
            auto empty = openvdb::FloatGrid::create(-3.0f);  // a brick of zero gradient only
            empty->setName("density@2,0,0");
            openvdb::MetaMap fileMeta;
            fileMeta.insertMeta("volcast_format", openvdb::StringMetadata("volcast-brick-store"));
            store::vdb::writeFile(dir.path() / "archive.vdb", {a, b, c, empty}, fileMeta,
                                  compression);

            store::vdb::LeafFileWriter writer(fileMeta, compression);
            auto la = asLeaves(*a);
            auto lb = asLeaves(*b);
            auto lc = asLeaves(*c);
            auto le = asLeaves(*empty);
            writer.add(la);
            writer.add(lb);
            writer.add(lc);
            writer.add(le);
            const store::FileDigest digest = writer.write(dir.path() / "leaves.vdb");

            const auto expected = fileBytes(dir.path() / "archive.vdb");
            const auto actual = fileBytes(dir.path() / "leaves.vdb");
            EXPECT_EQ(firstDifference(expected, actual), -1)
                << "sizes " << expected.size() << " and " << actual.size();
            EXPECT_EQ(digest.bytes, int64_t(actual.size()));

            // And stock OpenVDB reads back every voxel, active state and metadata.
            openvdb::io::File in((dir.path() / "leaves.vdb").string());
            in.open(/*delayLoad=*/false);
            auto read = openvdb::gridPtrCast<openvdb::FloatGrid>(in.readGrid("density@0,0,0"));
            ASSERT_TRUE(read);
            EXPECT_EQ(read->metaValue<std::string>("volcast_units"), "HU");
            EXPECT_EQ(read->activeVoxelCount(), a->activeVoxelCount());
            EXPECT_EQ(read->tree().leafCount(), a->tree().leafCount());
            int64_t differing = 0;
            for (auto leaf = a->tree().cbeginLeaf(); leaf; ++leaf)
                for (openvdb::Index i = 0; i < 512; ++i) {
                    const Coord c = leaf->offsetToGlobalCoord(i);
                    const float want =
                        toHalf ? float(openvdb::math::half(leaf->getValue(i))) : leaf->getValue(i);
                    differing += read->tree().getValue(c) != want ||
                                 read->tree().isValueOn(c) != leaf->isValueOn(i);
                }
            EXPECT_EQ(differing, 0);
        }
}

}  // namespace
}  // namespace volcast
