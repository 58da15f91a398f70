#pragma once
/// @file volcast/Store.h
/// The brick store: its schema and manifest, reading bricks and summaries, writing chunks.
/// Stores are folders of OpenVDB chunk files that `io::File` and `vdb_print` read as they are.
#include "store/Manifest.h"
#include "store/StoreReader.h"
#include "store/StoreSchema.h"
#include "store/StoreWriter.h"
