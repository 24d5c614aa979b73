//! Files: ParaView output, the run folder's manifest and checkpoint, `.npy` arrays and SVG plots.
//! Nothing here runs a simulation.
//!
//! * [`vtk`]: VTK PolyData frames (`.vtp`) and their series (`.pvd`): the one VTK writer.
//! * [`mesh_files`]: Gmsh / OBJ readers; OBJ, Gmsh and VTK writers of rest meshes.
//! * [`folder`]: the run folder: manifest, checkpoint, observables, atomic writes.
//! * [`npy`]: reading and writing `.npy` arrays.
//! * [`plot`]: line plots as SVG (sweeps, phase diagrams, continuation branches, benchmarks).

pub mod csv;
pub mod folder;
pub mod mesh_files;
pub mod npy;
pub mod plot;
pub mod vtk;
