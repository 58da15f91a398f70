#pragma once
/// @file volcast/Convert.h
/// Converting scans (raw, MetaImage, NRRD, DICOM) or any VolumeSource into a brick store in
/// bounded memory, and the synthetic phantoms the tests and the demo use.
#include "converters/Convert.h"
#include "converters/VolumeSource.h"
#include "synth/Phantom.h"
