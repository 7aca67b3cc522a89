"""Analysis of jaxsph runs: phase diagram, phase statistics, lengths, fits and figures.

numpy / scipy / matplotlib on snapshot arrays, usable from notebooks; the equation of state is
:mod:`jaxsph.eos` (its functions are plain arithmetic and accept numpy arrays).
"""

from .figures import plot_conduction_profiles as plot_conduction_profiles
from .figures import plot_density_slice as plot_density_slice
from .figures import plot_kinetic_energy as plot_kinetic_energy
from .figures import plot_length_family as plot_length_family
from .figures import plot_lengths as plot_lengths
from .figures import plot_phase_paths as plot_phase_paths
from .figures import plot_profiles as plot_profiles
from .figures import plot_temperature_slice as plot_temperature_slice
from .fits import FitResult as FitResult
from .fits import fit_power_law as fit_power_law
from .fits import fit_two_regimes as fit_two_regimes
from .lengths import characteristic_lengths as characteristic_lengths
from .lengths import length_shift as length_shift
from .lengths import nearest_other_phase_distance as nearest_other_phase_distance
from .phases import binned_profile as binned_profile
from .phases import demixing_markers as demixing_markers
from .phases import phase_labels as phase_labels
from .phases import phase_stats as phase_stats
from .phases import rho_threshold as rho_threshold
from .thermo import binodal as binodal
from .thermo import binodal_curve as binodal_curve
from .thermo import conduction_profile as conduction_profile
from .thermo import conduction_profile_fourier as conduction_profile_fourier
from .thermo import critical_point as critical_point
from .thermo import gibbs as gibbs
from .thermo import lever_rule as lever_rule
from .thermo import pressure as pressure
from .thermo import spinodal_curve as spinodal_curve
from .thermo import spinodal_densities as spinodal_densities
from .thermo import vapour_density_from_fraction as vapour_density_from_fraction
