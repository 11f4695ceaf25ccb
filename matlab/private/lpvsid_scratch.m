function [dir, cleanup] = lpvsid_scratch()
%LPVSID_SCRATCH A fresh temporary directory and an onCleanup object that
%   removes it when the caller returns or fails.
dir = tempname();
mkdir(dir);
cleanup = onCleanup(@() remove(dir));
end

function remove(dir)
if exist(dir, 'dir') == 7
  if exist('OCTAVE_VERSION', 'builtin')
    % Octave asks before a recursive removal unless told not to.
    confirm_recursive_rmdir(false, 'local');
  end
  rmdir(dir, 's');
end
end
