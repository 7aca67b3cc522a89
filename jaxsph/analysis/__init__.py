"""Analysis of jaxsph runs: phase diagram, phase statistics, lengths, fits and figures.

numpy / scipy / matplotlib on snapshot arrays, usable from notebooks; the equation of state is
:mod:`jaxsph.physics.eos` (its functions are plain arithmetic and accept numpy arrays).
"""

from jaxsph.analysis.figures import plot_conduction_profiles as plot_conduction_profiles
from jaxsph.analysis.figures import plot_density_slice as plot_density_slice
from jaxsph.analysis.figures import plot_kinetic_energy as plot_kinetic_energy
from jaxsph.analysis.figures import plot_length_family as plot_length_family
from jaxsph.analysis.figures import plot_lengths as plot_lengths
from jaxsph.analysis.figures import plot_phase_paths as plot_phase_paths
from jaxsph.analysis.figures import plot_profiles as plot_profiles
from jaxsph.analysis.figures import plot_temperature_slice as plot_temperature_slice
from jaxsph.analysis.fits import FitResult as FitResult
from jaxsph.analysis.fits import fit_power_law as fit_power_law
from jaxsph.analysis.fits import fit_two_regimes as fit_two_regimes
from jaxsph.analysis.lengths import characteristic_lengths as characteristic_lengths
from jaxsph.analysis.lengths import length_shift as length_shift
from jaxsph.analysis.lengths import nearest_other_phase_distance as nearest_other_phase_distance
from jaxsph.analysis.phases import binned_profile as binned_profile
from jaxsph.analysis.phases import demixing_markers as demixing_markers
from jaxsph.analysis.phases import phase_labels as phase_labels
from jaxsph.analysis.phases import phase_stats as phase_stats
from jaxsph.analysis.phases import rho_threshold as rho_threshold
from jaxsph.analysis.thermo import binodal as binodal
from jaxsph.analysis.thermo import binodal_curve as binodal_curve
from jaxsph.analysis.thermo import conduction_profile as conduction_profile
from jaxsph.analysis.thermo import conduction_profile_fourier as conduction_profile_fourier
from jaxsph.analysis.thermo import critical_point as critical_point
from jaxsph.analysis.thermo import curved_coexistence as curved_coexistence
from jaxsph.analysis.thermo import gibbs as gibbs
from jaxsph.analysis.thermo import lever_rule as lever_rule
from jaxsph.analysis.thermo import pressure as pressure
from jaxsph.analysis.thermo import spinodal_curve as spinodal_curve
from jaxsph.analysis.thermo import spinodal_densities as spinodal_densities
from jaxsph.analysis.thermo import vapour_density_from_fraction as vapour_density_from_fraction
from jaxsph.core.lazy import lazy_attributes  # noqa: E402 (submodules not imported above)

__getattr__ = lazy_attributes(__name__)
