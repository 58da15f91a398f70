#!/usr/bin/env python3
"""VTK's volume mappers as the peer of `volcast bench render --vtk`.

Renders a raw float32 volume with vtkFixedPointVolumeRayCastMapper (CPU) or
vtkGPUVolumeRayCastMapper (OpenGL, here Mesa llvmpipe under Xvfb) with the same camera, image
size, sample distance and 1D transfer function as volcast, and reports the time of the first
frame (from the volume in memory to the image: mapper set-up, upload, shader compilation) and
the median of `frames` (default 5) later frames. Made to sample as volcast does (PLATFORM.md): no automatic
sample distances, no jitter, image sample distance 1, no interactive adjustment; the scalar
opacity unit distance is volcast's (the transfer function's unitDistanceMm, by default the
shortest voxel edge), so both take opacity per the same world length.

Run under Xvfb (VTK renders only through X here), e.g.
  xvfb-run -a -s "-screen 0 2048x2048x24 +extension GLX -noreset" env LIBGL_ALWAYS_SOFTWARE=1 \
    GALLIUM_DRIVER=llvmpipe LP_NUM_THREADS=2 VTK_SMP_MAX_THREADS=2 /usr/bin/python3 \
    tools/bench/vtk_peer.py scene.json
where scene.json holds: raw, dims, spacing, origin, mapper ("fixed" | "gpu"), width, height, eye,
target, up, fovYDeg, stepMm, unitDistanceMm, points [[x, r, g, b, a], ...], shading {ambient,
diffuse, specular, shininess} or null, output (PNG, linear 8-bit RGB over black as VTK writes it),
frames (optional). Prints one JSON line: {"mapper", "firstSeconds", "medianSeconds", "seconds"}.
"""
import json
import statistics
import sys
import time

# Import only the modules needed: importing all of vtk turns the NRRD reader into an MPI
# reader that fails without a controller (PLATFORM.md).
from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
from vtkmodules.vtkIOImage import vtkImageReader2
from vtkmodules.vtkRenderingCore import (vtkColorTransferFunction, vtkRenderer,
                                         vtkRenderWindow, vtkVolume, vtkVolumeProperty,
                                         vtkWindowToImageFilter)
from vtkmodules.vtkIOImage import vtkPNGWriter
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (registers the OpenGL backend)
import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401
from vtkmodules.vtkRenderingVolume import vtkFixedPointVolumeRayCastMapper
from vtkmodules.vtkRenderingVolumeOpenGL2 import vtkOpenGLGPUVolumeRayCastMapper


def main():
    scene = json.load(open(sys.argv[1]))
    nx, ny, nz = scene["dims"]
    # vtkImageReader2 reads the raw file as volcast does: x fastest, no Y flip (PLATFORM.md:
    # it flips Y unless FileLowerLeftOn).
    reader = vtkImageReader2()
    reader.SetFileName(scene["raw"])
    reader.SetDataScalarTypeToFloat()
    reader.SetDataByteOrderToLittleEndian()
    reader.SetNumberOfScalarComponents(1)
    reader.SetFileDimensionality(3)
    reader.SetDataExtent(0, nx - 1, 0, ny - 1, 0, nz - 1)
    reader.SetDataSpacing(*scene["spacing"])
    reader.SetDataOrigin(*scene.get("origin", [0, 0, 0]))
    reader.FileLowerLeftOn()
    reader.Update()
    image = reader.GetOutput()

    color = vtkColorTransferFunction()
    opacity = vtkPiecewiseFunction()
    for x, r, g, b, al in scene["points"]:
        color.AddRGBPoint(x, r, g, b)
        opacity.AddPoint(x, al)
    prop = vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(scene["unitDistanceMm"])
    prop.SetInterpolationTypeToLinear()
    if scene.get("shading"):
        s = scene["shading"]
        prop.ShadeOn()
        prop.SetAmbient(s["ambient"])
        prop.SetDiffuse(s["diffuse"])
        prop.SetSpecular(s["specular"])
        prop.SetSpecularPower(s["shininess"])
    else:
        prop.ShadeOff()

    if scene["mapper"] == "fixed":
        mapper = vtkFixedPointVolumeRayCastMapper()
        mapper.SetImageSampleDistance(1.0)
        mapper.SetAutoAdjustSampleDistances(False)
        mapper.SetSampleDistance(scene["stepMm"])
        mapper.SetInteractiveSampleDistance(scene["stepMm"])
    else:
        mapper = vtkOpenGLGPUVolumeRayCastMapper()
        mapper.SetAutoAdjustSampleDistances(False)
        mapper.SetSampleDistance(scene["stepMm"])
        mapper.SetUseJittering(False)
        mapper.SetImageSampleDistance(1.0)
    mapper.SetInputData(image)
    volume = vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)

    renderer = vtkRenderer()
    renderer.SetBackground(0, 0, 0)
    renderer.AddVolume(volume)
    cam = renderer.GetActiveCamera()
    cam.SetPosition(*scene["eye"])
    cam.SetFocalPoint(*scene["target"])
    cam.SetViewUp(*scene["up"])
    cam.SetViewAngle(scene["fovYDeg"])
    renderer.ResetCameraClippingRange()
    window = vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(scene["width"], scene["height"])
    window.AddRenderer(renderer)

    t0 = time.perf_counter()
    window.Render()  # the first frame: uploads, shader compilation
    first = time.perf_counter() - t0
    seconds = []
    for _ in range(scene.get("frames", 5)):
        # Touch the camera and volume so that every Render() really renders (otherwise a
        # mapper may hand back its last image).
        cam.Modified()
        volume.Modified()
        t0 = time.perf_counter()
        window.Render()
        seconds.append(time.perf_counter() - t0)
    grab = vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    grab.Update()
    writer = vtkPNGWriter()
    writer.SetFileName(scene["output"])
    writer.SetInputConnection(grab.GetOutputPort())
    writer.Write()
    print(json.dumps({"mapper": scene["mapper"], "firstSeconds": first,
                      "medianSeconds": statistics.median(seconds), "seconds": seconds}))


if __name__ == "__main__":
    main()
