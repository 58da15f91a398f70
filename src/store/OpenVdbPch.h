// Precompiled header of volcast_volume: OpenVDB costs ~10 s per translation unit otherwise.
#pragma once
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>
